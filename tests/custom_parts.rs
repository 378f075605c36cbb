//! Networks and update rules of the user's own (the examples' ones) get what critic's own get:
//! learning to the built-in thresholds (tests/learning.rs), checkpoints that restore bit for
//! bit, `Policy::load_with`, and a run folder whose config records the rule.

#[allow(dead_code)]
mod common;
#[allow(dead_code)]
#[path = "../examples/custom_network.rs"]
mod custom_network;
#[allow(dead_code)]
#[path = "../examples/custom_update.rs"]
mod custom_update;

use std::sync::atomic::AtomicBool;

use critic::{Policy, TrainConfig, Trainer};
use custom_network::{MyActor, MyCritic, my_networks};
use custom_update::ClippedVpg;

/// Trains the preset of `algo` on `env` with the example's ReLU + LayerNorm networks; returns
/// the recent training return and the last evaluation's.
fn train(algo: &str, env: &str, seed: u64) -> (f64, f64) {
    let mut config = TrainConfig::preset(algo, env).unwrap();
    config.seed = seed;
    let mut trainer = Trainer::builder(config)
        .networks(my_networks)
        .build()
        .unwrap();
    let mut eval = None;
    trainer
        .train(|s| {
            if let Some(e) = &s.eval {
                eval = Some(e.mean_return);
            }
        })
        .unwrap();
    (trainer.recent_return().unwrap(), eval.unwrap())
}

/// Seeds 1 to 3 of the preset of `algo` on `env` with the example's networks; the median is
/// asserted, as in tests/learning.rs.
fn train_seeds(name: &'static str, algo: &str, env: &str) -> common::SeedResults {
    common::over_seeds(name, &[1, 2, 3], |seed| train(algo, env, seed))
}

#[test]
fn vpg_50_with_networks_of_ones_own_balances_cartpole() {
    train_seeds(
        "vpg_50_with_networks_of_ones_own_balances_cartpole",
        "vpg",
        "CartPole-v1",
    )
    .assert_medians(400.0, 450.0);
}

/// With these networks (default Burn initialisation, ReLU and LayerNorm) the preset's 200k steps
/// are enough: seeds 1 to 10 end at a training return of -674 to -152 (median -199) and an
/// evaluation of -865 to -234.
#[test]
fn vpg_50_with_networks_of_ones_own_swings_up_pendulum() {
    train_seeds(
        "vpg_50_with_networks_of_ones_own_swings_up_pendulum",
        "vpg",
        "Pendulum-v1",
    )
    .assert_medians(-750.0, -1000.0);
}

#[test]
fn networks_of_ones_own_restore_bit_for_bit_and_load_as_a_policy() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = TrainConfig::preset("ppo", "Pendulum-v1").unwrap();
    config.total_steps = 10 * config.batch_size() as u64;
    let builder = || Trainer::builder(config.clone()).networks(my_networks);
    let mut trainer = builder().build().unwrap();
    for _ in 0..3 {
        trainer.iteration().unwrap();
    }
    trainer.save_checkpoint(&dir.path().join("ckpt")).unwrap();
    let mut resumed = builder().build().unwrap();
    resumed.restore(&dir.path().join("ckpt")).unwrap();
    for _ in 0..3 {
        let (a, b) = (trainer.iteration().unwrap(), resumed.iteration().unwrap());
        assert_eq!((a.update, a.episode_return), (b.update, b.episode_return));
    }
    let device = burn::tensor::Device::flex();
    let policy: Policy<MyActor, MyCritic> =
        Policy::load_with(&dir.path().join("ckpt"), &device, my_networks).unwrap();
    let obs = [0.5, 0.5, 0.1];
    let value = policy.value(&obs).unwrap();
    assert!(value.is_finite(), "{value}");
    // The built-in networks do not fit these weights.
    assert!(Policy::load(&dir.path().join("ckpt"), &device).is_err());
}

#[test]
fn a_rule_of_ones_own_is_recorded_and_a_resume_must_give_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut config = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    config.total_steps = 2 * config.batch_size() as u64;
    let rule = |max_advantage| ClippedVpg {
        value_steps: 5,
        max_advantage,
    };
    let builder = |steps, r| {
        let config = TrainConfig {
            total_steps: steps,
            ..config.clone()
        };
        Trainer::builder(config).update(r)
    };
    let stop = AtomicBool::new(false);
    let steps = config.total_steps;
    critic::run_with(builder(steps, rule(2.0)), &out, &stop, |_, _| {}).unwrap();
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        saved.contains("name = \"clipped-vpg\"") && saved.contains("max_advantage = 2.0"),
        "{saved}"
    );
    // The rule's policy steps per iteration, which config.toml cannot say, for `critic plot`.
    let status = critic::run::read_status(&out).unwrap();
    assert_eq!(status.policy_steps_per_iteration, Some(1));
    match critic::resume_with(builder(2 * steps, rule(3.0)), &out, &stop, |_, _| {}) {
        Err(critic::TrainError::ConfigChanged { key, message, .. }) => {
            assert_eq!(key, "algo.max_advantage", "{message}")
        }
        other => panic!(
            "expected ConfigChanged, got {:?}",
            other.map(|s| s.env_steps)
        ),
    }
    let done = critic::resume_with(builder(2 * steps, rule(2.0)), &out, &stop, |_, _| {}).unwrap();
    assert_eq!(done.env_steps, 2 * steps);
    // Without the rule, the config names an algo critic does not have.
    let loaded = TrainConfig::load_complete(&out.join("config.toml")).unwrap();
    let err = Trainer::new(loaded).err().unwrap().to_string();
    assert!(err.contains("unknown algo `clipped-vpg`"), "{err}");
}

/// The example's rule, counting three policy steps per iteration (a count config.toml cannot
/// say), to see that the run records the rule's own count and `critic plot` uses it.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
struct ThreeStepClip(ClippedVpg);

impl critic::UpdateRule for ThreeStepClip {
    const NAME: &'static str = "three-step-clip";
}

impl critic::PolicyUpdate for ThreeStepClip {
    fn plan(
        &self,
        batch_len: usize,
        rng: &mut critic::algo::UpdateRng,
    ) -> critic::algo::UpdatePlan {
        self.0.plan(batch_len, rng)
    }

    fn update_actor<P: critic::PolicyNetwork>(
        &self,
        learner: &mut critic::algo::ActorLearner<'_, P>,
        batch: &critic::algo::Batch,
        plan: &critic::algo::UpdatePlan,
    ) -> Result<critic::algo::ActorStats, critic::algo::NonFinite> {
        self.0.update_actor(learner, batch, plan)
    }

    fn update_critic<V: critic::ValueNetwork>(
        &self,
        learner: &mut critic::algo::CriticLearner<'_, V>,
        batch: &critic::algo::Batch,
        plan: &critic::algo::UpdatePlan,
    ) -> Result<critic::algo::CriticStats, critic::algo::NonFinite> {
        self.0.update_critic(learner, batch, plan)
    }

    fn policy_steps(&self, _batch_size: usize) -> u64 {
        3
    }
}

#[test]
fn a_rules_own_policy_step_count_is_recorded_and_plotted() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut config = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    config.total_steps = 2 * config.batch_size() as u64;
    let rule = ThreeStepClip(ClippedVpg {
        value_steps: 5,
        max_advantage: 2.0,
    });
    let builder = Trainer::builder(config).update(rule);
    critic::run_with(builder, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
    let status = critic::run::read_status(&out).unwrap();
    assert_eq!(status.policy_steps_per_iteration, Some(3));
    let run = critic::results::RunData::load(&out).unwrap();
    let x: Vec<f64> = run
        .series_by_policy_steps("env_steps")
        .iter()
        .map(|p| p.0)
        .collect();
    assert_eq!(x, [3.0, 6.0]);
}
