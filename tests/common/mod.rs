//! Helpers shared by the integration tests.
#![allow(dead_code)]

use critic::{TrainConfig, Trainer};

/// Trains `config` (on `config.device`) with an evaluation env; returns the mean return of the
/// last 20 training episodes and the final deterministic evaluation's mean return.
pub fn train(config: TrainConfig) -> (f64, f64) {
    let mut trainer = Trainer::new(config).unwrap();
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
