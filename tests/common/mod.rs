//! Helpers shared by the integration tests.
#![allow(dead_code)]

use critic::burn::tensor::Device;
use critic::{TrainConfig, Trainer};

/// Trains `config` on `device` with an evaluation env; returns the mean return of the last 20
/// training episodes and the final deterministic evaluation's mean return.
pub fn train(config: TrainConfig, device: Device) -> (f64, f64) {
    let envs = critic::envs::make_vec(&config.env, config.num_envs).unwrap();
    let eval_env = critic::envs::make(&config.env).unwrap();
    let mut trainer = Trainer::new(config, envs, device)
        .unwrap()
        .with_eval_env(eval_env);
    let mut last_eval = None;
    trainer
        .train(|s| {
            if let Some(e) = &s.eval {
                last_eval = Some(e.mean_return);
            }
        })
        .unwrap();
    (
        trainer.recent_return().unwrap(),
        last_eval.expect("the last iteration evaluates"),
    )
}
