//! The learning-rate study: runs of one env and setting that differ only in their learning rate
//! (`policy_lr` = `value_lr`, the paper's Figure of robustness to the learning rate), drawn as
//! the final evaluation return against the learning rate, and tabled by learning rate.
//!
//! A line is every run with the same env, budget (`total_steps`) and config but for the seed,
//! the keys of [`super::IGNORED_KEYS`] and the two learning rates, set equal; it needs two
//! learning rates at least. Its label is that of a group ([`super::group_runs`]) without the
//! learning rate (`VPG-50`, `PPO gae_lambda=1.0`).

use super::summary::cell;
use super::{Identity, RunData, env_title, identity, label_settings, mean_std, setting_order};
use crate::TrainConfig;
use crate::plot::{Curve, Figure, Panel};

/// The file name (without extension) and title of the learning-rate figure.
pub const LR_FIGURE: (&str, &str) = (
    "lr_study",
    "Final return against the learning rate (mean ± std)",
);

/// The runs of one line at one learning rate.
#[derive(Clone, Debug, PartialEq)]
pub struct LrPoint {
    /// `policy_lr` and `value_lr` alike.
    pub lr: f64,
    /// Indices of its runs in the slice given to [`lr_lines`], in order of seed.
    pub runs: Vec<usize>,
}

/// One setting on one env at several learning rates.
#[derive(Clone, Debug, PartialEq)]
pub struct LrLine {
    /// The env's full id.
    pub env: String,
    /// The setting's label, without the learning rate (`VPG-50`, `PPO`).
    pub label: String,
    /// What every line on this env holds away from its preset, but for the learning rate
    /// (`gae_lambda=1.0`), as in [`super::Group::off_preset`].
    pub off_preset: Vec<String>,
    /// Its learning rates, in increasing order.
    pub points: Vec<LrPoint>,
    /// The learning rate of the setting's preset (`configs/`), where it is one of `points`'.
    pub preset_lr: Option<f64>,
}

/// The learning-rate lines of `runs` (see the module's doc): envs in order of first appearance,
/// within an env VPG by K, then PPO, then by label. Empty when the runs hold no such study.
pub fn lr_lines(runs: &[RunData]) -> Vec<LrLine> {
    // Runs with tied learning rates, by env and by config without the learning rates.
    let mut classes: Vec<(String, Identity, Vec<usize>)> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        if r.config.policy_lr != r.config.value_lr {
            continue;
        }
        let mut id = identity(&r.config);
        id.retain(|(k, _)| k != "policy_lr" && k != "value_lr");
        id.push(("total_steps".into(), r.config.total_steps.to_string()));
        id.sort();
        let env = r.env_id();
        match classes.iter_mut().find(|(e, k, _)| *e == env && *k == id) {
            Some((_, _, members)) => members.push(i),
            None => classes.push((env, id, vec![i])),
        }
    }
    let rates = |members: &[usize]| {
        let mut lrs: Vec<f64> = members.iter().map(|&i| runs[i].config.policy_lr).collect();
        lrs.sort_by(f64::total_cmp);
        lrs.dedup();
        lrs
    };
    classes.retain(|(_, _, members)| rates(members).len() >= 2);
    let mut envs: Vec<&str> = Vec::new();
    for (env, _, _) in &classes {
        if !envs.contains(&env.as_str()) {
            envs.push(env);
        }
    }
    let mut lines = Vec::new();
    for env in envs {
        let on_env: Vec<&(String, Identity, Vec<usize>)> =
            classes.iter().filter(|c| c.0 == env).collect();
        let configs: Vec<(&Identity, &TrainConfig)> = on_env
            .iter()
            .map(|(_, id, members)| (id, &runs[members[0]].config))
            .collect();
        let (labels, off_preset) = label_settings(&configs);
        let mut env_lines: Vec<((u8, usize), LrLine)> = on_env
            .iter()
            .zip(labels)
            .map(|((_, _, members), label)| {
                let config = &runs[members[0]].config;
                let lrs = rates(members);
                let points = lrs
                    .iter()
                    .map(|&lr| {
                        let mut at: Vec<usize> = members
                            .iter()
                            .copied()
                            .filter(|&i| runs[i].config.policy_lr == lr)
                            .collect();
                        at.sort_by_key(|&i| runs[i].config.seed);
                        LrPoint { lr, runs: at }
                    })
                    .collect();
                let line = LrLine {
                    env: env.to_string(),
                    label,
                    off_preset: off_preset.clone(),
                    points,
                    preset_lr: preset_lr(config).filter(|lr| lrs.contains(lr)),
                };
                (setting_order(config), line)
            })
            .collect();
        env_lines.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.label.cmp(&b.1.label)));
        lines.extend(env_lines.into_iter().map(|(_, l)| l));
    }
    lines
}

/// The learning rate of `config`'s preset (its algorithm on its env), where the preset ties
/// the two.
fn preset_lr(config: &TrainConfig) -> Option<f64> {
    let preset = TrainConfig::preset(config.algo.name(), &config.env).ok()?;
    (preset.policy_lr == preset.value_lr).then_some(preset.policy_lr)
}

/// The final evaluations (last `eval_return`) of `point`'s runs that have one.
fn finals(runs: &[RunData], point: &LrPoint) -> Vec<f64> {
    point
        .runs
        .iter()
        .filter_map(|&i| runs[i].last_value("eval_return"))
        .collect()
}

/// The indices of the runs the other figures draw: every run but those of a line's learning
/// rates other than its preset's (a line without one keeps all its runs), so that those figures
/// show the study's settings as the paper ran them, one line each.
pub(super) fn curve_runs(runs: &[RunData], lines: &[LrLine]) -> Vec<usize> {
    let left_out: Vec<usize> = lines
        .iter()
        .filter_map(|l| l.preset_lr.map(|lr| (l, lr)))
        .flat_map(|(l, lr)| l.points.iter().filter(move |p| p.lr != lr))
        .flat_map(|p| p.runs.iter().copied())
        .collect();
    (0..runs.len()).filter(|i| !left_out.contains(i)).collect()
}

/// `n seeds`, `1 seed`, or `2-3 seeds` when the points of a line have different counts.
fn seeds(counts: &[usize]) -> String {
    let (lo, hi) = (
        counts.iter().copied().min().unwrap_or(0),
        counts.iter().copied().max().unwrap_or(0),
    );
    match (lo, hi) {
        (1, 1) => "1 seed".into(),
        (lo, hi) if lo == hi => format!("{hi} seeds"),
        (lo, hi) => format!("{lo}-{hi} seeds"),
    }
}

/// The learning-rate figure of `lines`: a panel per env, the final evaluation return (mean +-
/// std over seeds) against the learning rate on a log scale, a line per setting with a dot at
/// each learning rate.
pub fn lr_figure(runs: &[RunData], lines: &[LrLine]) -> Figure {
    let mut envs: Vec<&str> = Vec::new();
    for l in lines {
        if !envs.contains(&l.env.as_str()) {
            envs.push(&l.env);
        }
    }
    let curve = |line: &LrLine| {
        let stats: Vec<(f64, f64, f64, usize)> = line
            .points
            .iter()
            .filter_map(|p| {
                let values = finals(runs, p);
                (!values.is_empty()).then(|| {
                    let (mean, std) = mean_std(&values);
                    (p.lr, mean, std, values.len())
                })
            })
            .collect();
        let counts: Vec<usize> = stats.iter().map(|s| s.3).collect();
        Curve {
            label: format!("{} ({})", line.label, seeds(&counts)),
            points: stats.iter().map(|s| (s.0, s.1)).collect(),
            band: if counts.iter().any(|&n| n > 1) {
                stats.iter().map(|s| (s.0, s.1 - s.2, s.1 + s.2)).collect()
            } else {
                Vec::new()
            },
        }
    };
    let panels = envs
        .iter()
        .map(|env| Panel {
            title: env_title(
                env,
                lines
                    .iter()
                    .find(|l| l.env == *env)
                    .map_or(&[][..], |l| &l.off_preset),
            ),
            x_label: "learning rate, policy_lr = value_lr (log scale)".into(),
            y_label: "final evaluation return".into(),
            curves: lines
                .iter()
                .filter(|l| l.env == *env)
                .map(curve)
                .filter(|c| !c.points.is_empty())
                .collect(),
            log_x: true,
            log_y: false,
            markers: true,
        })
        .collect();
    Figure {
        title: LR_FIGURE.1.to_string(),
        columns: envs.len().max(1),
        panels,
    }
}

/// The summary's section on the study: per env, a table with a row per line and a column per
/// learning rate, each cell the final evaluations' mean +- std (seeds); empty without lines.
pub(super) fn lr_markdown(runs: &[RunData], lines: &[LrLine]) -> String {
    if lines.is_empty() {
        return String::new();
    }
    let mut out = format!(
        "\n## Learning rate\n\n\
         The final evaluation of each run (its last), mean ± std over seeds (number of seeds), by \
         learning rate (`policy_lr` = `value_lr`, the column's value); drawn in `{}.png`.",
        LR_FIGURE.0
    );
    let kept: Vec<String> = lines
        .iter()
        .filter_map(|l| {
            l.preset_lr
                .map(|lr| format!("{} on {} at {lr}", l.label, l.env))
        })
        .collect();
    if !kept.is_empty() {
        out.push_str(&format!(
            " The other figures show each setting at its preset's learning rate only: {}.",
            kept.join(", ")
        ));
    }
    out.push('\n');
    let mut envs: Vec<&str> = Vec::new();
    for l in lines {
        if !envs.contains(&l.env.as_str()) {
            envs.push(&l.env);
        }
    }
    for env in envs {
        let on_env: Vec<&LrLine> = lines.iter().filter(|l| l.env == env).collect();
        let mut lrs: Vec<f64> = on_env
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.lr))
            .collect();
        lrs.sort_by(f64::total_cmp);
        lrs.dedup();
        let header: Vec<String> = lrs.iter().map(|lr| lr.to_string()).collect();
        out.push_str(&format!(
            "\n### {env}\n\n{}",
            super::summary::table_header(&["setting"], &header)
        ));
        for line in on_env {
            let cells: Vec<String> = lrs
                .iter()
                .map(|&lr| {
                    let values = line
                        .points
                        .iter()
                        .find(|p| p.lr == lr)
                        .map_or_else(Vec::new, |p| finals(runs, p));
                    cell(&values)
                })
                .collect();
            out.push_str(&format!("| {} | {} |\n", line.label, cells.join(" | ")));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{Algo, Ppo, Vpg};
    use std::path::Path;

    /// A Hopper run at learning rate `lr` whose last evaluation is `last`.
    fn run(algo: Algo, lr: f64, seed: u64, last: f64) -> RunData {
        let mut config = TrainConfig::preset(algo.name(), "Hopper").unwrap();
        config.algo = algo;
        (config.policy_lr, config.value_lr, config.seed) = (lr, lr, seed);
        let csv = format!("iteration,env_steps,eval_return\n1,2048,1\n2,4096,{last}\n");
        RunData::from_csv(Path::new("x"), config, &csv)
    }

    #[test]
    fn runs_that_differ_only_in_the_learning_rate_make_a_line_per_setting() {
        let vpg = Algo::Vpg(Vpg { value_steps: 50 });
        let ppo = Algo::Ppo(Ppo::default());
        let mut runs = vec![
            run(ppo.clone(), 1e-3, 1, 30.0),
            run(vpg.clone(), 3e-4, 1, 10.0),
            run(vpg.clone(), 3e-4, 2, 20.0),
            run(vpg.clone(), 1e-3, 1, 5.0),
            run(ppo.clone(), 3e-4, 1, 40.0),
            // Another budget: not part of the lines above, and alone at its rate.
            run(ppo.clone(), 1e-4, 1, 1.0),
        ];
        runs[5].config.total_steps = 7;
        // Untied learning rates: never part of a study.
        let mut untied = run(vpg.clone(), 1e-4, 1, 0.0);
        untied.config.value_lr = 1e-3;
        runs.push(untied);
        let lines = lr_lines(&runs);
        let got: Vec<(&str, Vec<(f64, Vec<usize>)>, Option<f64>)> = lines
            .iter()
            .map(|l| {
                let points = l.points.iter().map(|p| (p.lr, p.runs.clone())).collect();
                (l.label.as_str(), points, l.preset_lr)
            })
            .collect();
        assert_eq!(
            got,
            vec![
                (
                    "VPG-50",
                    vec![(3e-4, vec![1, 2]), (1e-3, vec![3])],
                    Some(3e-4)
                ),
                ("PPO", vec![(3e-4, vec![4]), (1e-3, vec![0])], Some(3e-4)),
            ]
        );
        // The other figures keep the preset's rate of each line, and every run outside them.
        assert_eq!(curve_runs(&runs, &lines), vec![1, 2, 4, 5, 6]);
        let fig = lr_figure(&runs, &lines);
        assert_eq!(fig.panels.len(), 1);
        let vpg_curve = &fig.panels[0].curves[0];
        assert_eq!(vpg_curve.label, "VPG-50 (1-2 seeds)");
        assert_eq!(vpg_curve.points, vec![(3e-4, 15.0), (1e-3, 5.0)]);
        assert_eq!(vpg_curve.band, vec![(3e-4, 10.0, 20.0), (1e-3, 5.0, 5.0)]);
        assert_eq!(fig.panels[0].curves[1].label, "PPO (1 seed)");
        assert!(fig.panels[0].curves[1].band.is_empty());
        assert!(fig.panels[0].log_x && fig.panels[0].markers);
        let md = lr_markdown(&runs, &lines);
        assert!(md.contains("| setting | 0.0003 | 0.001 |"), "{md}");
        assert!(
            md.contains("| VPG-50 | 15.0 ± 5.0 (2) | 5.0 ± 0.0 (1) |"),
            "{md}"
        );
        assert!(
            md.contains("| PPO | 40.0 ± 0.0 (1) | 30.0 ± 0.0 (1) |"),
            "{md}"
        );
        assert!(md.contains("VPG-50 on Hopper-v5 at 0.0003"), "{md}");
    }

    #[test]
    fn one_learning_rate_is_no_study() {
        let vpg = |k| Algo::Vpg(Vpg { value_steps: k });
        let runs = vec![run(vpg(50), 3e-4, 1, 1.0), run(vpg(10), 1e-3, 1, 1.0)];
        assert!(lr_lines(&runs).is_empty());
        assert_eq!(lr_markdown(&runs, &[]), "");
    }
}
