//! Networks and update rules of the user's own (the examples' ones) get what critic's own get:
//! learning to the built-in thresholds (tests/learning.rs), checkpoints that restore bit for
//! bit, `TrainedPolicy::load_with`, and a run folder whose config records the rule.

#[allow(dead_code)]
mod common;
#[allow(dead_code)]
#[path = "../examples/custom_network.rs"]
mod custom_network;
#[allow(dead_code)]
#[path = "../examples/custom_update.rs"]
mod custom_update;

use std::sync::atomic::AtomicBool;

use critic::{TrainConfig, TrainedPolicy, Trainer};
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
    let policy: TrainedPolicy<MyActor, MyCritic> =
        TrainedPolicy::load_with(&dir.path().join("ckpt"), &device, my_networks).unwrap();
    let obs = [0.5, 0.5, 0.1];
    let value = policy.value(&obs).unwrap();
    assert!(value.is_finite(), "{value}");
    // The config names the networks, and records no MLP widths they do not have.
    let saved = std::fs::read_to_string(dir.path().join("ckpt/config.toml")).unwrap();
    assert!(
        saved.contains("[networks]\ncustom = \"MyActor+MyCritic\"\n")
            && !saved.contains("[actor]")
            && !saved.contains("[critic]"),
        "{saved}"
    );
    // critic's own networks are not these: loading them, or training them, is refused.
    let err = TrainedPolicy::load(&dir.path().join("ckpt"), &device)
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("TrainedPolicy::load_with"),
        "{err}"
    );
    let saved = TrainConfig::load_complete(&dir.path().join("ckpt/config.toml")).unwrap();
    let err = Trainer::new(saved).err().unwrap().to_string();
    assert!(
        err.contains("give them to TrainerBuilder::networks"),
        "{err}"
    );
    // A resume with networks of another name is refused, naming the key.
    let named = Trainer::builder(config.clone()).networks_named("other", my_networks);
    let other = named.build().unwrap();
    let err = critic::config::first_difference(trainer.config(), other.config(), &[]);
    assert_eq!(err.as_deref(), Some("networks.custom"));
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
    // The rule's own number: a column of progress.csv, measured in every row, and a
    // TensorBoard scalar.
    let csv = critic::run::progress::read_column(&out.join("progress.csv"), "clipped_fraction");
    let clipped: Vec<f64> = csv.unwrap().iter().map(|p| p.1).collect();
    assert!(
        clipped.len() == 2 && clipped.iter().all(|f| (0.0..=1.0).contains(f)),
        "{clipped:?}"
    );
    let events = critic::run::tensorboard::find_event_file(&out).expect("an event file");
    let events = critic::run::tensorboard::read_events(&events).unwrap();
    let tagged = events
        .iter()
        .flat_map(|e| &e.scalars)
        .filter(|(tag, _)| tag == "rule/clipped_fraction")
        .count();
    assert_eq!(tagged, 2);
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
    let csv = critic::run::progress::read_column(&out.join("progress.csv"), "clipped_fraction");
    assert_eq!(
        csv.unwrap().len(),
        4,
        "the resumed rows have the rule's column too"
    );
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

    fn scalar_names(&self) -> Vec<String> {
        self.0.scalar_names()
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

#[test]
fn an_optimizer_and_schedule_of_ones_own_are_recorded_and_a_resume_must_give_the_same() {
    use critic::burn::optim::{AdamConfig, AdamWConfig};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut config = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    config.total_steps = 2 * config.batch_size() as u64;
    config.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 5 });
    let builder = |steps, weight_decay: f32| {
        let config = TrainConfig {
            total_steps: steps,
            ..config.clone()
        };
        Trainer::builder(config)
            .optimizers(
                AdamConfig::new().with_beta_2(0.99).with_epsilon(1e-7),
                AdamWConfig::new()
                    .with_weight_decay(weight_decay)
                    .with_epsilon(1e-7),
            )
            .lr_schedule("halving", |i, _| 0.5f64.powi(i as i32 - 1))
    };
    let stop = AtomicBool::new(false);
    let steps = config.total_steps;
    let mut rates = Vec::new();
    critic::run_with(builder(steps, 0.01), &out, &stop, |t, _| {
        rates.push(t.agent().policy_lr)
    })
    .unwrap();
    let lr = config.policy_lr;
    assert_eq!(
        rates,
        [lr, lr / 2.0],
        "the schedule's factor of iterations 1 and 2"
    );
    let saved = TrainConfig::load(&out.join("config.toml")).unwrap();
    assert_eq!(saved.adam_epsilon, 1e-7f32 as f64);
    assert_eq!(saved.policy_optimizer.beta_2, 0.99f32 as f64);
    assert_eq!(
        saved.value_optimizer.name,
        critic::config::OptimizerName::AdamW
    );
    assert_eq!(
        saved.lr_schedule,
        critic::config::LrSchedule::Custom("halving".into())
    );
    match critic::resume_with(builder(2 * steps, 0.02), &out, &stop, |_, _| {}) {
        Err(critic::TrainError::ConfigChanged { key, message, .. }) => {
            assert_eq!(key, "value_optimizer.weight_decay", "{message}")
        }
        other => panic!(
            "expected ConfigChanged, got {:?}",
            other.map(|s| s.env_steps)
        ),
    }
    let done = critic::resume_with(builder(2 * steps, 0.01), &out, &stop, |_, _| {}).unwrap();
    assert_eq!(done.env_steps, 2 * steps);
    // Without its function the schedule cannot be followed; Burn's AMSGrad is refused.
    let err = Trainer::new(saved).err().unwrap().to_string();
    assert!(err.contains("TrainerBuilder::lr_schedule"), "{err}");
    let amsgrad = Trainer::builder(config.clone())
        .optimizers(AdamConfig::new().with_amsgrad(true), AdamConfig::new())
        .build();
    let err = amsgrad.err().unwrap().to_string();
    assert!(err.contains("amsgrad is not supported"), "{err}");
    let two = Trainer::builder(config.clone())
        .optimizers(AdamConfig::new(), AdamConfig::new().with_epsilon(1e-3))
        .build();
    let err = two.err().unwrap().to_string();
    assert!(err.contains("give both the same"), "{err}");
}
