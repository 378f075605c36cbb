//! Bring your own env: register it by name, and it gets what critic's own envs get: a run
//! folder (`progress.csv`, TensorBoard events, crash-safe checkpoints), exact resume,
//! evaluation and `TrainedPolicy::load`. A binary that registers it and calls `critic_cli::main()`
//! gets the whole command line for it too, sweeps included (see `cli/examples/custom_cli.rs`).
//!
//! `cargo run --release -p critic --example custom_env`

#[path = "shared/reach_env.rs"]
mod reach_env;

use std::sync::atomic::AtomicBool;

use critic::{Algo, TrainConfig, TrainedPolicy, Vpg};
use reach_env::Reach;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    Reach::register()?;
    let config = TrainConfig {
        env: "Reach-v0".into(),
        algo: Algo::Vpg(Vpg { value_steps: 50 }),
        num_envs: 8,
        num_steps: 128,
        total_steps: 120 * 1024,
        eval_every: 40 * 1024,
        ..TrainConfig::default()
    };
    let out = std::env::temp_dir().join(format!("critic-custom-env-{}", std::process::id()));
    let stop = AtomicBool::new(false);
    // The first half, then a resume that extends it to the whole run.
    let half = TrainConfig {
        total_steps: config.total_steps / 2,
        ..config.clone()
    };
    let first = critic::run(&half, &out, &stop, |_, _| {})?;
    println!(
        "trained {} env steps into {}",
        first.env_steps,
        out.display()
    );
    let summary = critic::resume(&config, &out, &stop, |_, s| {
        if let Some(eval) = &s.eval {
            println!(
                "{} env steps: evaluation return {:.1}",
                s.env_steps, eval.mean_return
            );
        }
    })?;
    let eval = summary
        .last_eval
        .expect("the last iteration evaluates")
        .mean_return;
    println!(
        "resumed to {} env steps: evaluation return {eval:.1} (a random policy: about -25)",
        summary.env_steps
    );

    let policy = TrainedPolicy::load(&out, &burn::tensor::Device::flex())?;
    let mut env = critic::envs::make("Reach-v0")?;
    let settings = critic::eval::EvalSettings {
        episodes: 5,
        seed: 7,
        gamma: config.gamma,
        max_steps: 50,
    };
    println!(
        "the saved policy: {:.1}",
        policy.evaluate(env.as_mut(), settings)?.mean_return
    );
    std::fs::remove_dir_all(&out)?;
    if eval < -15.0 {
        return Err(format!("VPG-50 did not learn Reach-v0: evaluation return {eval:.1}").into());
    }
    Ok(())
}
