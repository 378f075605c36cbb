//! Learning is verified, not assumed: VPG-50 and PPO train the pure-Rust envs from their
//! presets (`configs/`) with a fixed seed and must reach a return threshold.
//!
//! Thresholds: CartPole-v1's maximum is 500; Pendulum-v1's random policy scores about -1200
//! to -1500 and a good one about -150 to -200. Acrobot-v1 gives -500 when it never swings up;
//! Gymnasium counts -100 as solved.

use critic::envs::wrappers::ClipAction;
use critic::{TrainConfig, Trainer};

/// Trains the preset for `algo` on `env`; returns the mean return of the last 20 training
/// episodes and the final deterministic evaluation's mean return.
fn train(algo: &str, env: &str) -> (f64, f64) {
    let config = TrainConfig::preset(algo, env).unwrap();
    let envs = critic::envs::make_vec(&config.env, config.num_envs).unwrap();
    let eval_env = Box::new(ClipAction::new(critic::envs::make(&config.env).unwrap()));
    let mut trainer = Trainer::new(config, envs, critic::device::Backend::Flex.device())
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

#[test]
fn vpg_50_balances_cartpole() {
    let (recent, eval) = train("vpg", "CartPole-v1");
    assert!(
        recent >= 475.0 && eval >= 475.0,
        "recent return {recent}, eval {eval}"
    );
}

#[test]
fn ppo_balances_cartpole() {
    let (recent, eval) = train("ppo", "CartPole-v1");
    assert!(
        recent >= 475.0 && eval >= 475.0,
        "recent return {recent}, eval {eval}"
    );
}

#[test]
fn vpg_50_swings_up_pendulum() {
    let (recent, eval) = train("vpg", "Pendulum-v1");
    assert!(
        recent >= -400.0 && eval >= -400.0,
        "recent return {recent}, eval {eval}"
    );
}

#[test]
fn ppo_swings_up_pendulum() {
    let (recent, eval) = train("ppo", "Pendulum-v1");
    assert!(
        recent >= -400.0 && eval >= -400.0,
        "recent return {recent}, eval {eval}"
    );
}

#[test]
fn ppo_swings_up_acrobot() {
    let (recent, eval) = train("ppo", "Acrobot-v1");
    assert!(
        recent >= -150.0 && eval >= -150.0,
        "recent return {recent}, eval {eval}"
    );
}
