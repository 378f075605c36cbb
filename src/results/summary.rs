//! `summary.md`: final evaluation returns, mean +- std over seeds, in the layout of the paper's
//! table (a row per setting, a column per env), with the paper's own numbers beside critic's
//! (`paper.rs`) and the learning-rate study's table (`lr_study.rs`) where the runs have them.

use super::{Group, RunData, envs_of, first_at_or_after, mean_std};

/// `mean +- std (n)` of `values`, or `-` for none.
pub(super) fn cell(values: &[f64]) -> String {
    if values.is_empty() {
        return "-".into();
    }
    let (mean, std) = mean_std(values);
    format!("{mean:.1} ± {std:.1} ({})", values.len())
}

/// Steps as `1M`, `2.5M`, `200k`, or the number.
pub(super) fn steps(s: u64) -> String {
    match s {
        s if s >= 1_000_000 && s % 100_000 == 0 => format!("{}M", s as f64 / 1e6),
        s if s >= 1_000 && s % 1_000 == 0 => format!("{}k", s / 1_000),
        s => s.to_string(),
    }
}

/// A markdown table with a row per setting label and a column per env; `value` gives a run's
/// number, and each cell is the mean +- std over the group's runs that have one.
/// The header of a Markdown table and its rule: `| A | B | c1 | c2 |` then `|---|...|`.
pub(super) fn table_header(first: &[&str], columns: &[impl AsRef<str>]) -> String {
    let names: Vec<&str> = first
        .iter()
        .copied()
        .chain(columns.iter().map(AsRef::as_ref))
        .collect();
    format!(
        "| {} |\n|{}\n",
        names.join(" | "),
        "---|".repeat(names.len())
    )
}

fn table(
    runs: &[RunData],
    groups: &[Group],
    envs: &[&str],
    value: impl Fn(&RunData) -> Option<f64>,
) -> String {
    let mut labels: Vec<&str> = Vec::new();
    for g in groups {
        if !labels.contains(&g.label.as_str()) {
            labels.push(&g.label);
        }
    }
    let mut out = table_header(&["setting"], envs);
    for label in labels {
        let cells: Vec<String> = envs
            .iter()
            .map(|env| {
                let values: Vec<f64> = groups
                    .iter()
                    .filter(|g| g.env == *env && g.label == label)
                    .flat_map(|g| g.runs.iter().filter_map(|&i| value(&runs[i])))
                    .collect();
                cell(&values)
            })
            .collect();
        out.push_str(&format!("| {label} | {} |\n", cells.join(" | ")));
    }
    out
}

/// The text of `summary.md` for `groups` of `runs`: evaluation return at each run's end and at
/// each of `step_counts` (the first evaluation at or after it) that some run reached, beside
/// the paper's table where runs of its settings reached its budgets, by learning rate where the
/// runs hold a learning-rate study, the value-estimation error at the end, and the list of
/// runs.
pub fn summary_markdown(runs: &[RunData], groups: &[Group], step_counts: &[u64]) -> String {
    let envs = envs_of(groups);
    let last = |r: &RunData, column: &str| r.series("env_steps", column).last().map(|p| p.1);
    let mut out = String::from(
        "# Results\n\n\
         Deterministic evaluation return: mean ± std over seeds (population std, as `numpy.std`), \
         with the number of seeds in brackets. Each evaluation averages the run's \
         `eval_episodes` episodes.\n\n",
    );
    for env in &envs {
        if let Some(g) = groups
            .iter()
            .find(|g| g.env == *env && !g.off_preset.is_empty())
        {
            out.push_str(&format!(
                "Every run on {env} is set away from its preset (`configs/`) in: `{}`.\n\n",
                g.off_preset.join(" ")
            ));
        }
    }
    let budgets: Vec<String> = envs
        .iter()
        .map(|env| {
            let mut s: Vec<u64> = groups
                .iter()
                .filter(|g| g.env == *env)
                .flat_map(|g| g.runs.iter().map(|&i| runs[i].env_steps() as u64))
                .collect();
            s.sort_unstable();
            s.dedup();
            let list: Vec<String> = s.iter().map(|v| v.to_string()).collect();
            format!("{env}: {}", list.join(", "))
        })
        .collect();
    out.push_str(&format!(
        "## At the end of each run\n\nThe last evaluation of each run (env steps trained: {}).\n\n",
        budgets.join("; ")
    ));
    let at_end = table(runs, groups, &envs, |r| last(r, "eval_return"));
    out.push_str(&at_end);
    for &s in step_counts {
        let reached = runs.iter().any(|r| r.env_steps() >= s as f64);
        if !reached {
            continue;
        }
        let at_s = table(runs, groups, &envs, |r| {
            first_at_or_after(&r.series("env_steps", "eval_return"), s as f64)
        });
        out.push_str(&format!("\n## At {} env steps\n\n", steps(s)));
        if at_s == at_end {
            out.push_str(&format!(
                "The same as at the end: each run's first evaluation at or after {s} env steps is its last.\n"
            ));
        } else {
            out.push_str(&format!(
                "The first evaluation at or after {s} env steps, for the runs that reached it.\n\n{at_s}"
            ));
        }
    }
    out.push_str(&super::paper::paper_markdown(runs, step_counts));
    out.push_str(&super::lr_study::lr_markdown(runs, &super::lr_lines(runs)));
    out.push_str(
        "\n## Value-estimation error at the end\n\n\
         η(s0) = discounted return − V(s0) of the last evaluation's episodes; it should shrink \
         towards 0 as the critic gets more steps.\n\n",
    );
    out.push_str(&table(runs, groups, &envs, |r| last(r, "value_error")));
    out.push_str("\n## Runs\n\n| env | setting | seed | env steps | last evaluation | folder |\n|---|---|---|---|---|---|\n");
    for g in groups {
        for &i in &g.runs {
            let r = &runs[i];
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                g.env,
                g.label,
                r.config.seed,
                r.env_steps() as u64,
                last(r, "eval_return").map_or("-".into(), |v| format!("{v:.1}")),
                r.dir
                    .file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into_owned())
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TrainConfig;
    use crate::algo::{Algo, Ppo};
    use crate::results::group_runs;
    use std::path::Path;

    #[test]
    fn the_table_averages_seeds_at_the_end_and_at_fixed_steps() {
        let run = |algo: Algo, seed, evals: &[(u64, f64)]| {
            let mut csv = String::from("iteration,env_steps,eval_return,value_error\n");
            for (i, (s, v)) in evals.iter().enumerate() {
                csv.push_str(&format!("{},{s},{v},{}\n", i + 1, v / 10.0));
            }
            let config = TrainConfig {
                env: "Hopper".into(),
                algo,
                seed,
                ..TrainConfig::default()
            };
            RunData::from_csv(Path::new(&format!("vpg-{seed}")), config, &csv)
        };
        let vpg = TrainConfig::default().algo;
        let runs = vec![
            run(
                vpg.clone(),
                1,
                &[(500_000, 100.0), (1_001_472, 1000.0), (2_000_000, 3000.0)],
            ),
            run(
                vpg,
                2,
                &[(500_000, 300.0), (1_001_472, 2000.0), (2_000_000, 2000.0)],
            ),
            run(Algo::Ppo(Ppo::default()), 1, &[(1_001_472, 1500.0)]),
        ];
        let md = summary_markdown(&runs, &group_runs(&runs), &[1_000_000, 5_000_000]);
        // End: VPG (3000, 2000): 2500 +- 500; at 1M: (1000, 2000): 1500 +- 500.
        assert!(md.contains("| VPG-50 | 2500.0 ± 500.0 (2) |"), "{md}");
        assert!(md.contains("## At 1M env steps"), "{md}");
        assert!(md.contains("| VPG-50 | 1500.0 ± 500.0 (2) |"), "{md}");
        assert!(md.contains("| PPO | 1500.0 ± 0.0 (1) |"), "{md}");
        // No run reached 5M: no table for it.
        assert!(!md.contains("5M"), "{md}");
        // At 2M every run's first evaluation at or after it is its last: no second table.
        let md2 = summary_markdown(&runs[..2], &group_runs(&runs[..2]), &[2_000_000]);
        assert!(
            md2.contains("## At 2M env steps\n\nThe same as at the end"),
            "{md2}"
        );
        // The value error at the end: (300, 200) / 1 -> 250 +- 50.
        assert!(md.contains("| VPG-50 | 250.0 ± 50.0 (2) |"), "{md}");
        assert!(
            md.contains("| Hopper-v5 | VPG-50 | 2 | 2000000 | 2000.0 | vpg-2 |"),
            "{md}"
        );
    }
}
