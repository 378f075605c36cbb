//! The paper's figures: one panel per env (and per quantity, where a figure shows several), one
//! line per setting, the mean over seeds with a +-1 std band.

use super::{Group, RunData, aggregate, envs_of};
use crate::plot::{Curve, Figure, Panel};

/// What a figure puts on its x axis.
#[derive(Clone, Copy, Debug, PartialEq)]
enum X {
    EnvSteps,
    PolicySteps,
}

/// One row of panels: a `progress.csv` column.
struct Quantity {
    column: &'static str,
    label: &'static str,
    log_y: bool,
}

struct Spec {
    name: &'static str,
    title: &'static str,
    x: X,
    rows: &'static [Quantity],
}

const fn q(column: &'static str, label: &'static str, log_y: bool) -> Quantity {
    Quantity {
        column,
        label,
        log_y,
    }
}

const SPECS: [Spec; 6] = [
    Spec {
        name: "eval_return",
        title: "Deterministic evaluation return (mean ± std over seeds)",
        x: X::EnvSteps,
        rows: &[q("eval_return", "evaluation return", false)],
    },
    Spec {
        name: "train_return",
        title: "Training return: episodes ending in each iteration (mean ± std over seeds)",
        x: X::EnvSteps,
        rows: &[q("episode_return", "training return", false)],
    },
    Spec {
        name: "value_error",
        title: "Value-estimation error η(s0) = discounted return − V(s0), evaluation episodes",
        x: X::EnvSteps,
        rows: &[q("value_error", "η(s0)", false)],
    },
    Spec {
        name: "value_loss",
        title: "Full-batch value loss before and after each update (geometric mean ± std)",
        x: X::EnvSteps,
        rows: &[
            q("value_loss_before", "value loss before", true),
            q("value_loss_after", "value loss after", true),
        ],
    },
    Spec {
        name: "trust_region",
        title: "Probability ratios of each update, and PPO's clip fraction",
        x: X::EnvSteps,
        rows: &[
            q("ratio_max", "max ratio", false),
            q("ratio_min", "min ratio", false),
            q("clip_fraction", "clip fraction", false),
        ],
    },
    Spec {
        name: "return_vs_policy_steps",
        title: "Evaluation return against the policy's gradient steps",
        x: X::PolicySteps,
        rows: &[q("eval_return", "evaluation return", false)],
    },
];

/// The figures' file names (without extension) and what each shows, in the order
/// [`figures`] returns them.
pub fn figure_names() -> impl Iterator<Item = (&'static str, &'static str)> {
    SPECS.iter().map(|s| (s.name, s.title))
}

/// The mean +- std curve of `group` for `column`.
fn curve(runs: &[RunData], group: &Group, column: &str, x: X, log_y: bool) -> Curve {
    let series: Vec<Vec<(f64, f64)>> = group
        .runs
        .iter()
        .map(|&i| match x {
            X::EnvSteps => runs[i].series("env_steps", column),
            X::PolicySteps => runs[i].series_by_policy_steps(column),
        })
        .collect();
    let bands = aggregate(&series, log_y);
    let n = group.runs.len();
    Curve {
        label: format!(
            "{} ({n} seed{})",
            group.label,
            if n == 1 { "" } else { "s" }
        ),
        points: bands.iter().map(|b| (b.x, b.mean)).collect(),
        band: if n > 1 {
            bands.iter().map(|b| (b.x, b.low, b.high)).collect()
        } else {
            Vec::new()
        },
    }
}

/// Every figure of [`figure_names`] for `groups` of `runs`, with its file name.
pub fn figures(runs: &[RunData], groups: &[Group]) -> Vec<(&'static str, Figure)> {
    let envs = envs_of(groups);
    SPECS
        .iter()
        .map(|spec| {
            let mut panels = Vec::new();
            for quantity in spec.rows {
                for env in &envs {
                    let off_preset = groups
                        .iter()
                        .find(|g| g.env == *env)
                        .map_or(&[][..], |g| &g.off_preset);
                    let env_title = super::env_title(env, off_preset);
                    let curves = groups
                        .iter()
                        .filter(|g| g.env == *env)
                        .map(|g| curve(runs, g, quantity.column, spec.x, quantity.log_y))
                        .filter(|c| !c.points.is_empty())
                        .collect();
                    panels.push(Panel {
                        title: if spec.rows.len() > 1 {
                            format!("{env_title}: {}", quantity.label)
                        } else {
                            env_title
                        },
                        x_label: match spec.x {
                            X::EnvSteps => "env steps".into(),
                            X::PolicySteps => "policy gradient steps (log scale)".into(),
                        },
                        y_label: quantity.label.to_string(),
                        curves,
                        log_x: spec.x == X::PolicySteps,
                        log_y: quantity.log_y,
                        markers: false,
                    });
                }
            }
            (
                spec.name,
                Figure {
                    title: spec.title.to_string(),
                    columns: envs.len().max(1),
                    panels,
                },
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TrainConfig;
    use crate::results::group_runs;
    use std::path::Path;

    #[test]
    fn a_figure_has_a_panel_per_env_and_quantity_and_a_line_per_setting() {
        let csv = |k: f64| {
            format!(
                "iteration,env_steps,eval_return,value_loss_before,value_loss_after,ratio_max,ratio_min,clip_fraction\n\
                 1,100,{k},10,1,1.1,0.9,\n2,200,{},100,10,1.2,0.8,\n",
                2.0 * k
            )
        };
        let run = |env: &str, seed, k| {
            let config = TrainConfig {
                seed,
                ..TrainConfig::preset("vpg", env).unwrap()
            };
            RunData::from_csv(Path::new("x"), config, &csv(k))
        };
        let runs = vec![
            run("CartPole-v1", 1, 1.0),
            run("CartPole-v1", 2, 3.0),
            run("Pendulum-v1", 1, 5.0),
        ];
        let groups = group_runs(&runs);
        let figs = figures(&runs, &groups);
        assert_eq!(figs.len(), figure_names().count());
        let (name, eval) = &figs[0];
        assert_eq!(*name, "eval_return");
        assert_eq!((eval.columns, eval.panels.len()), (2, 2));
        let c = &eval.panels[0].curves[0];
        assert_eq!(c.label, "VPG-50 (2 seeds)");
        assert_eq!(c.points, vec![(100.0, 2.0), (200.0, 4.0)]);
        assert_eq!(c.band, vec![(100.0, 1.0, 3.0), (200.0, 2.0, 6.0)]);
        // One seed: no band.
        assert!(eval.panels[1].curves[0].band.is_empty());
        let (_, trust) = &figs[4];
        assert_eq!(trust.panels.len(), 6);
        assert_eq!(trust.panels[0].title, "CartPole-v1: max ratio");
        // VPG has no clip fraction: its panels are empty.
        assert!(trust.panels[4].curves.is_empty());
        let (_, by_policy) = &figs[5];
        assert_eq!(
            by_policy.panels[0].curves[0].points,
            vec![(1.0, 2.0), (2.0, 4.0)]
        );
        assert!(by_policy.panels[0].log_x);
    }
}
