//! Same seed, same backend, same machine: the same run, bit for bit (timing columns aside).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use critic::run::progress::{COLUMNS, TIMING_COLUMNS};
use critic::{TrainConfig, run};

fn csv_without_timings(path: &Path) -> Vec<Vec<String>> {
    let keep: Vec<bool> = COLUMNS
        .iter()
        .map(|c| !TIMING_COLUMNS.contains(c))
        .collect();
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            l.split(',')
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(f, _)| f.to_string())
                .collect()
        })
        .collect()
}

fn run_twice(algo: &str, env: &str, steps: u64) {
    let mut config = TrainConfig::preset(algo, env).unwrap();
    config.total_steps = steps;
    config.eval_every = steps / 2;
    let dir = tempfile::tempdir().unwrap();
    let stop = AtomicBool::new(false);
    let rows: Vec<_> = ["a", "b"]
        .iter()
        .map(|name| {
            let out = dir.path().join(name);
            run(&config, &out, &stop, |_, _| {}).unwrap();
            csv_without_timings(&out.join("progress.csv"))
        })
        .collect();
    assert!(rows[0].len() > 2, "the run logged {} lines", rows[0].len());
    assert_eq!(
        rows[0], rows[1],
        "two runs with seed {} differ",
        config.seed
    );
    let mut other = config.clone();
    other.seed += 1;
    let out = dir.path().join("c");
    run(&other, &out, &stop, |_, _| {}).unwrap();
    assert_ne!(
        rows[0],
        csv_without_timings(&out.join("progress.csv")),
        "another seed gave the same run"
    );
}

#[test]
fn vpg_runs_with_one_seed_are_identical() {
    run_twice("vpg", "Pendulum-v1", 128 * 6);
}

#[test]
fn ppo_runs_with_one_seed_are_identical() {
    run_twice("ppo", "CartPole-v1", 2048 * 3);
}
