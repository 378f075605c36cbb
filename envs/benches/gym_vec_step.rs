//! Env steps per second of 16 x `Hopper-v5`: critic's `VecEnv` over the Gymnasium adapter
//! against a plain Python loop over 16 `gymnasium.make("Hopper-v5")` envs doing the same work
//! (step each env with a fixed action, reset it when its episode ends), in the same process
//! and interpreter. A third figure steps the same adapter envs one by one from Rust, outside
//! `VecEnv`, so each step attaches to the interpreter on its own: what batching the vector
//! under one attachment saves.
//!
//! Run: `cargo bench -p critic-envs --bench gym_vec_step` (needs the venv:
//! `bash scripts/setup-python.sh`). `GYM_BENCH_STEPS` sets the timed vector steps per round
//! (default 1250, i.e. 20,000 env steps), `GYM_BENCH_ROUNDS` the rounds (default 3), and
//! `GYM_BENCH_ENV` the Gymnasium id (default `Hopper-v5`; `CartPole-v1`, whose steps are ~15
//! times cheaper, shows the adapter's own overhead). All three use Gymnasium's env, even for
//! ids critic also has natively.

use std::time::Instant;

use critic_envs::gymnasium::{GymEnv, python_setup, with_python};
use critic_envs::wrappers::{ClipAction, RecordEpisodeStatistics};
use critic_envs::{Action, Env, Space, VecEnv};
use pyo3::prelude::*;
use pyo3::types::PyDict;

const NUM_ENVS: usize = 16;
const WARMUP: usize = 100;

/// One adapter env with the wrappers `critic_envs::make_vec` puts on it for training.
fn make(id: &str) -> Box<dyn Env> {
    Box::new(RecordEpisodeStatistics::new(ClipAction::new(
        GymEnv::make(id).unwrap_or_else(|e| panic!("{e}")),
    )))
}

/// Env `i`'s fixed action: a small pattern inside a Box's bounds, or `i % n`.
fn fixed_actions(space: &Space) -> Vec<Action> {
    (0..NUM_ENVS)
        .map(|i| match space {
            Space::Discrete(n) => Action::Discrete(i % n),
            Space::Box(b) => Action::Box(
                (0..b.flat_dim())
                    .map(|j| {
                        let x = ((i * 3 + j * 5) % 7) as f64 / 6.0 * 0.4 - 0.2;
                        x.clamp(b.low[j], b.high[j])
                    })
                    .collect(),
            ),
        })
        .collect()
}

/// `(seconds, episode ends)` of `steps` vector steps through a `VecEnv`.
fn vec_env(id: &str, steps: usize) -> (f64, usize) {
    let mut envs = VecEnv::new((0..NUM_ENVS).map(|_| make(id)).collect()).unwrap();
    envs.reset(0).unwrap();
    let actions = fixed_actions(envs.action_space());
    for _ in 0..WARMUP {
        envs.step(&actions).unwrap();
    }
    let mut ends = 0;
    let start = Instant::now();
    for _ in 0..steps {
        let step = envs.step(&actions).unwrap();
        ends += step.final_obs.iter().flatten().count();
    }
    (start.elapsed().as_secs_f64(), ends)
}

/// The same envs stepped one at a time from Rust, each call attaching on its own.
fn one_by_one(id: &str, steps: usize) -> (f64, usize) {
    let mut envs: Vec<Box<dyn Env>> = (0..NUM_ENVS).map(|_| make(id)).collect();
    for (i, env) in envs.iter_mut().enumerate() {
        env.reset(Some(i as u64)).unwrap();
    }
    let actions = fixed_actions(envs[0].action_space());
    let mut run = |steps: usize| {
        let mut ends = 0;
        for _ in 0..steps {
            for (env, action) in envs.iter_mut().zip(&actions) {
                let step = env.step(action).unwrap();
                if step.done() {
                    env.reset(None).unwrap();
                    ends += 1;
                }
            }
        }
        ends
    };
    run(WARMUP);
    let start = Instant::now();
    let ends = run(steps);
    (start.elapsed().as_secs_f64(), ends)
}

/// The plain Python loop, timed in Python.
fn python_loop(id: &str, space: &Space, steps: usize) -> (f64, usize) {
    with_python(|py| {
        let locals = PyDict::new(py);
        locals.set_item("env_id", id).unwrap();
        match space {
            Space::Discrete(_) => {
                let a: Vec<usize> = fixed_actions(space)
                    .iter()
                    .map(|a| match a {
                        Action::Discrete(a) => *a,
                        Action::Box(_) => unreachable!(),
                    })
                    .collect();
                locals.set_item("actions", a).unwrap();
                locals.set_item("discrete", true).unwrap();
            }
            Space::Box(_) => {
                let a: Vec<Vec<f64>> = fixed_actions(space)
                    .iter()
                    .map(|a| match a {
                        Action::Box(a) => a.clone(),
                        Action::Discrete(_) => unreachable!(),
                    })
                    .collect();
                locals.set_item("actions", a).unwrap();
                locals.set_item("discrete", false).unwrap();
            }
        }
        locals.set_item("warmup", WARMUP).unwrap();
        locals.set_item("steps", steps).unwrap();
        py.run(
            cr#"
import time

import gymnasium as gym
import numpy as np

envs = [gym.make(env_id) for _ in range(len(actions))]
for i, env in enumerate(envs):
    env.reset(seed=i)
# Box actions as rows of one float32 array (as a policy's batch would be), Discrete as ints.
acts = actions if discrete else np.array(actions, dtype=np.float32)


def run(steps):
    ends = 0
    for _ in range(steps):
        for i, env in enumerate(envs):
            obs, reward, terminated, truncated, info = env.step(acts[i])
            if terminated or truncated:
                obs, info = env.reset()
                ends += 1
    return ends


run(warmup)
start = time.perf_counter()
ends = run(steps)
elapsed = time.perf_counter() - start
for env in envs:
    env.close()
"#,
            Some(&locals),
            None,
        )
        .unwrap();
        let get = |k: &str| locals.get_item(k).unwrap().unwrap();
        (
            get("elapsed").extract().unwrap(),
            get("ends").extract().unwrap(),
        )
    })
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to filter here.
    let info = python_setup(None).unwrap_or_else(|e| panic!("{e}"));
    let id = std::env::var("GYM_BENCH_ENV").unwrap_or_else(|_| "Hopper-v5".into());
    let space = GymEnv::make(&id)
        .unwrap_or_else(|e| panic!("{e}"))
        .action_space()
        .clone();
    let steps = env_usize("GYM_BENCH_STEPS", 1250);
    let rounds = env_usize("GYM_BENCH_ROUNDS", 3);
    let total = steps * NUM_ENVS;
    println!("{info}");
    println!(
        "{NUM_ENVS} x {id}, fixed actions, autoreset; {total} env steps per round after \
         {WARMUP} warm-up vector steps; {rounds} rounds"
    );
    let mut results: [(&str, Vec<f64>); 3] = [
        ("plain Python loop", vec![]),
        ("VecEnv (adapter)", vec![]),
        ("adapter, one attach per step", vec![]),
    ];
    for round in 0..rounds {
        let runs = [
            python_loop(&id, &space, steps),
            vec_env(&id, steps),
            one_by_one(&id, steps),
        ];
        for ((name, rates), (secs, ends)) in results.iter_mut().zip(runs) {
            let rate = total as f64 / secs;
            println!("round {round}: {name:<30} {rate:>9.0} env steps/s ({ends} episode ends)");
            rates.push(rate);
        }
    }
    let best = |rates: &[f64]| rates.iter().cloned().fold(0.0, f64::max);
    let median = |rates: &[f64]| {
        let mut r = rates.to_vec();
        r.sort_by(f64::total_cmp);
        r[r.len() / 2]
    };
    println!("over {rounds} rounds (best, median):");
    for (name, rates) in &results {
        println!(
            "  {name:<30} {:>9.0} {:>9.0} env steps/s",
            best(rates),
            median(rates)
        );
    }
    let ratio = |i: usize, f: &dyn Fn(&[f64]) -> f64| f(&results[i].1) / f(&results[0].1);
    println!(
        "VecEnv / plain Python loop = {:.3} (best), {:.3} (median); one attach per step / plain \
         Python loop = {:.3} (best), {:.3} (median)",
        ratio(1, &best),
        ratio(1, &median),
        ratio(2, &best),
        ratio(2, &median)
    );
}
