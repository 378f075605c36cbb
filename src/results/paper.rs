//! The paper's reference table (PAPER.md, "Reference results": Wang et al., ICML 2025, 5 seeds
//! on MuJoCo's -v3 envs) and critic's runs of the same settings beside it, in its layout: a row
//! per algorithm and GAE lambda, a table per env.

use super::summary::{cell, steps};
use super::{IGNORED_KEYS, RunData, first_at_or_after};
use crate::algo::Algo;
use crate::config::{TrainConfig, first_difference};

/// The paper's envs (as critic names them) and the env steps its table reports each at.
pub const PAPER_ENVS: [(&str, u64); 3] = [
    ("Hopper-v5", 5_000_000),
    ("Walker2d-v5", 5_000_000),
    ("HalfCheetah-v5", 10_000_000),
];

/// The paper's rows: algorithm, GAE lambda, and the return's mean and std on each env of
/// [`PAPER_ENVS`].
const PAPER_ROWS: [(&str, f64, [(f64, f64); 3]); 4] = [
    (
        "VPG-100",
        0.95,
        [(2601.57, 232.14), (3457.79, 646.70), (4928.88, 807.04)],
    ),
    (
        "VPG-100",
        1.0,
        [(2323.28, 436.24), (3123.83, 987.58), (4381.30, 222.15)],
    ),
    (
        "PPO",
        0.95,
        [(1965.29, 478.14), (2527.74, 507.40), (4488.60, 2699.54)],
    ),
    (
        "PPO",
        1.0,
        [(1611.46, 541.32), (1431.50, 612.17), (2604.08, 1237.80)],
    ),
];

/// Seeds behind each of the paper's numbers.
const PAPER_SEEDS: usize = 5;

/// The row of the paper's table (0 to 3: VPG-100 and PPO, each at GAE lambda 0.95 then 1.0)
/// whose setting `config` runs: VPG with 100 value steps or PPO, GAE lambda 0.95 or 1.0, every
/// other hyperparameter its preset's (`configs/`), on one of [`PAPER_ENVS`]. The keys of
/// [`IGNORED_KEYS`] and the device may differ.
pub fn paper_row(config: &TrainConfig) -> Option<usize> {
    let env = critic_envs::task_id(&config.env);
    if !PAPER_ENVS.iter().any(|(e, _)| *e == env) {
        return None;
    }
    let name = match &config.algo {
        Algo::Vpg(v) if v.value_steps == 100 => "vpg",
        Algo::Ppo(_) => "ppo",
        _ => return None,
    };
    let mut preset = TrainConfig::preset(name, &config.env).ok()?;
    if name == "vpg" {
        preset.algo = config.algo.clone();
    }
    let ignore: Vec<&str> = IGNORED_KEYS
        .iter()
        .copied()
        .chain(["gae_lambda", "device"])
        .collect();
    if first_difference(config, &preset, &ignore).is_some() {
        return None;
    }
    let display = config.algo.display_name();
    PAPER_ROWS
        .iter()
        .position(|(algo, lambda, _)| *algo == display && *lambda == config.gae_lambda)
}

/// The summary's section beside the paper: for each of [`PAPER_ENVS`] that runs of a paper
/// setting ([`paper_row`]) trained to the paper's budget on, a table of the paper's rows with
/// those runs' evaluation return at each of `step_counts` below the budget and at the budget
/// (the first evaluation at or after it), then the paper's. Runs that stopped short of the
/// budget are left out of it. Empty when no env has one.
pub(super) fn paper_markdown(runs: &[RunData], step_counts: &[u64]) -> String {
    let rows: Vec<Option<usize>> = runs.iter().map(|r| paper_row(&r.config)).collect();
    let mut tables = String::new();
    for (e, &(env, budget)) in PAPER_ENVS.iter().enumerate() {
        // The runs trained to the paper's budget, each reported at every step count.
        let on_env: Vec<usize> = (0..runs.len())
            .filter(|&i| rows[i].is_some() && runs[i].env_id() == env)
            .filter(|&i| runs[i].env_steps() >= budget as f64)
            .collect();
        if on_env.is_empty() {
            continue;
        }
        let mut at: Vec<u64> = step_counts
            .iter()
            .copied()
            .filter(|&s| s < budget)
            .chain([budget])
            .collect();
        at.sort_unstable();
        at.dedup();
        let mut columns: Vec<String> = at
            .iter()
            .map(|&s| format!("critic at {}", steps(s)))
            .collect();
        columns.push(format!("paper at {}", steps(budget)));
        tables.push_str(&format!(
            "\n### {env} (the paper: {} env steps)\n\n{}",
            steps(budget),
            super::summary::table_header(&["algorithm", "GAE λ"], &columns)
        ));
        for (row, (algo, lambda, reference)) in PAPER_ROWS.iter().enumerate() {
            let cells: Vec<String> = at
                .iter()
                .map(|&s| {
                    let values: Vec<f64> = on_env
                        .iter()
                        .filter(|&&i| rows[i] == Some(row))
                        .filter_map(|&i| {
                            first_at_or_after(&runs[i].series("env_steps", "eval_return"), s as f64)
                        })
                        .collect();
                    cell(&values)
                })
                .collect();
            let (mean, std) = reference[e];
            tables.push_str(&format!(
                "| {algo} | {lambda:?} | {} | {mean:.2} ± {std:.2} ({PAPER_SEEDS}) |\n",
                cells.join(" | ")
            ));
        }
    }
    if tables.is_empty() {
        return tables;
    }
    format!(
        "\n## Beside the paper\n\n\
         The paper's table (Wang et al., ICML 2025; PAPER.md): the return after 5M env steps on \
         Hopper and Walker2d and after 10M on HalfCheetah, mean ± std over {PAPER_SEEDS} seeds, \
         on MuJoCo's -v3 envs. Beside it, critic's runs of the same settings (VPG-100 or PPO, \
         the preset's other hyperparameters, GAE λ 0.95 or 1.0) on the -v5 envs that trained \
         to the paper's budget: their first evaluation at or after each step count, mean ± std \
         over seeds (number of seeds); `-` where there is none. An env has a table once one \
         such run reached the budget.\n{tables}"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{Ppo, Vpg};
    use std::path::Path;

    fn config(algo: Algo, env: &str, gae_lambda: f64) -> TrainConfig {
        let mut c = TrainConfig::preset(algo.name(), env).unwrap();
        c.algo = algo;
        c.gae_lambda = gae_lambda;
        c
    }

    #[test]
    fn only_the_papers_settings_on_its_envs_have_a_row() {
        let vpg = |k| Algo::Vpg(Vpg { value_steps: k });
        let ppo = Algo::Ppo(Ppo::default());
        assert_eq!(paper_row(&config(vpg(100), "Hopper", 0.95)), Some(0));
        assert_eq!(paper_row(&config(vpg(100), "Walker2d-v5", 1.0)), Some(1));
        assert_eq!(
            paper_row(&config(ppo.clone(), "HalfCheetah", 0.95)),
            Some(2)
        );
        let mut c = config(ppo.clone(), "Hopper", 1.0);
        (c.seed, c.total_steps, c.env_threads) = (3, 10_000, 2);
        assert_eq!(paper_row(&c), Some(3));
        // Another K, another lambda, another env, another hyperparameter: no row.
        assert_eq!(paper_row(&config(vpg(50), "Hopper", 0.95)), None);
        assert_eq!(paper_row(&config(vpg(100), "Hopper", 0.9)), None);
        assert_eq!(paper_row(&config(vpg(100), "Ant", 0.95)), None);
        let mut c = config(vpg(100), "Hopper", 0.95);
        c.policy_lr = 1e-3;
        assert_eq!(paper_row(&c), None);
        let mut c = config(ppo, "Hopper", 0.95);
        c.algo = Algo::Ppo(Ppo {
            epochs: 1,
            ..Ppo::default()
        });
        assert_eq!(paper_row(&c), None);
    }

    #[test]
    fn the_table_sits_beside_the_papers_numbers_once_a_run_reached_the_budget() {
        let run = |algo: Algo, env: &str, lambda, seed, evals: &[(u64, f64)]| {
            let mut c = config(algo, env, lambda);
            c.seed = seed;
            let mut csv = String::from("iteration,env_steps,eval_return\n");
            for (i, (s, v)) in evals.iter().enumerate() {
                csv.push_str(&format!("{},{s},{v}\n", i + 1));
            }
            RunData::from_csv(Path::new("x"), c, &csv)
        };
        let vpg100 = Algo::Vpg(Vpg { value_steps: 100 });
        let ppo = Algo::Ppo(Ppo::default());
        let runs = vec![
            run(
                vpg100.clone(),
                "Hopper",
                0.95,
                1,
                &[(1_001_472, 100.0), (5_001_216, 1000.0)],
            ),
            run(
                vpg100.clone(),
                "Hopper",
                0.95,
                2,
                &[(1_001_472, 300.0), (5_001_216, 2000.0)],
            ),
            run(
                ppo.clone(),
                "Hopper",
                1.0,
                1,
                &[(1_001_472, 50.0), (5_001_216, 70.0)],
            ),
            // VPG-50 is not a paper setting; Walker2d stopped before 5M.
            run(
                Algo::Vpg(Vpg { value_steps: 50 }),
                "Hopper",
                0.95,
                1,
                &[(5_001_216, 9.0)],
            ),
            run(ppo, "Walker2d", 0.95, 1, &[(1_001_472, 5.0)]),
            // A run of a paper setting that stopped at 1M: not part of the table.
            run(vpg100.clone(), "Hopper", 0.95, 3, &[(1_001_472, 9999.0)]),
        ];
        let md = paper_markdown(&runs, &[1_000_000, 5_000_000]);
        assert!(md.contains("## Beside the paper"), "{md}");
        assert!(md.contains("5 seeds"), "{md}");
        assert!(md.contains("-v3"), "{md}");
        assert!(
            md.contains(
                "### Hopper-v5 (the paper: 5M env steps)\n\n\
                 | algorithm | GAE λ | critic at 1M | critic at 5M | paper at 5M |\n"
            ),
            "{md}"
        );
        assert!(
            md.contains(
                "| VPG-100 | 0.95 | 200.0 ± 100.0 (2) | 1500.0 ± 500.0 (2) | 2601.57 ± 232.14 (5) |"
            ),
            "{md}"
        );
        assert!(
            md.contains("| VPG-100 | 1.0 | - | - | 2323.28 ± 436.24 (5) |"),
            "{md}"
        );
        assert!(
            md.contains("| PPO | 1.0 | 50.0 ± 0.0 (1) | 70.0 ± 0.0 (1) | 1611.46 ± 541.32 (5) |"),
            "{md}"
        );
        assert!(!md.contains("### Walker2d"), "{md}");
        // No run at a paper budget: no section.
        assert_eq!(paper_markdown(&runs[4..], &[1_000_000]), "");
        // HalfCheetah's table goes to 10M.
        let hc = vec![run(vpg100, "HalfCheetah", 0.95, 1, &[(10_000_768, 4000.0)])];
        let md = paper_markdown(&hc, &[1_000_000, 5_000_000]);
        assert!(
            md.contains(
                "| algorithm | GAE λ | critic at 1M | critic at 5M | critic at 10M | paper at 10M |"
            ),
            "{md}"
        );
        assert!(md.contains("| VPG-100 | 0.95 | 4000.0 ± 0.0 (1) | 4000.0 ± 0.0 (1) | 4000.0 ± 0.0 (1) | 4928.88 ± 807.04 (5) |"), "{md}");
    }
}
