//! Burn's RL traits (feature `rl`): a `burn::rl::Environment` trains with critic through
//! `BurnEnv`, and a trained policy acts through `burn::rl::Policy` as it does through
//! `TrainedPolicy::act`.
#![cfg(feature = "rl")]

use std::sync::atomic::AtomicBool;

use critic::burn::rl::{Environment, Policy, PolicyState, StepResult};
use critic::burn::tensor::{Device, Tensor, TensorData};
use critic::burn_rl::BurnEnv;
use critic::envs::{Action, BoxSpace, Env, Space, VecEnv};
use critic::{ActMode, TrainConfig, TrainedPolicy, Trainer};

/// A point on a line, pushed by the action; the episode ends when it reaches 0 (reward -|x|
/// per step), or is cut after 40 steps.
#[derive(Clone)]
struct Reach {
    x: f64,
    start: f64,
}

impl Environment for Reach {
    type State = f64;
    type Action = f64;
    const MAX_STEPS: usize = 40;

    fn state(&self) -> f64 {
        self.x
    }

    fn step(&mut self, action: f64) -> StepResult<f64> {
        self.x += 0.1 * action;
        StepResult {
            next_state: self.x,
            reward: -self.x.abs(),
            done: self.x.abs() < 0.05,
            truncated: false,
        }
    }

    fn reset(&mut self) {
        self.x = self.start;
    }
}

fn reach(start: f64) -> BurnEnv<Reach> {
    let space = |low: f64, high: f64| {
        Space::Box(BoxSpace {
            low: vec![low],
            high: vec![high],
            shape: vec![1],
        })
    };
    BurnEnv::new(
        "Reach-v0",
        Reach { x: start, start },
        space(f64::NEG_INFINITY, f64::INFINITY),
        space(-1.0, 1.0),
        |x| vec![*x],
        |a| match a {
            Action::Box(v) => v[0],
            Action::Discrete(_) => unreachable!("a Box action space"),
        },
    )
}

#[test]
fn a_burn_environment_keeps_its_episodes_ends() {
    let mut env = reach(1.0);
    assert_eq!(env.max_episode_steps(), Some(40));
    assert!(
        env.step(&Action::Box(vec![1.0])).is_err(),
        "no step before reset"
    );
    assert_eq!(env.reset(Some(3)).unwrap().obs, [1.0]);
    // Pushed away, the episode runs into the step limit: truncated, not terminated.
    for i in 1..=40 {
        let step = env.step(&Action::Box(vec![5.0])).unwrap();
        assert_eq!(step.truncated, i == 40, "step {i}");
        assert!(!step.terminated);
    }
    assert!(
        env.step(&Action::Box(vec![1.0])).is_err(),
        "the episode has ended"
    );
    // Pushed home (the action clipped to 1), it terminates.
    env.reset(None).unwrap();
    let ends: Vec<bool> = (0..10)
        .map(|_| env.step(&Action::Box(vec![-3.0])).unwrap().terminated)
        .collect();
    assert_eq!(ends.iter().filter(|t| **t).count(), 1);
    assert!(ends[9] && (env.inner().x).abs() < 0.05, "{ends:?}");
}

#[test]
fn a_policy_trained_on_a_burn_environment_acts_through_burns_policy_trait() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut config = TrainConfig::preset("vpg", "Pendulum-v1").unwrap();
    config.env = "Reach-v0".into();
    config.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 5 });
    config.num_envs = 4;
    config.num_steps = 64;
    config.total_steps = 3 * config.batch_size() as u64;
    config.eval_every = 0;
    let envs: Vec<Box<dyn Env>> = (0..4)
        .map(|i| Box::new(reach(0.5 + 0.25 * i as f64)) as Box<dyn Env>)
        .collect();
    let builder = Trainer::builder(config).envs(VecEnv::new(envs).unwrap());
    let summary = critic::run_with(builder, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
    assert_eq!(summary.iterations, 3);

    let device = Device::flex();
    let trained = TrainedPolicy::load(&out, &device).unwrap();
    let mut burn_policy = trained.to_burn(0);
    let rows = [0.3f64, -1.2, 2.0];
    let obs = Tensor::<2>::from_data(
        TensorData::new(rows.iter().map(|x| *x as f32).collect(), [3, 1]),
        &device,
    );
    let (actions, context) = burn_policy.action(obs.clone(), true);
    assert_eq!(context.len(), 3);
    let actions = critic::tensor::to_f32s(actions);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    for (row, a) in rows.iter().zip(&actions) {
        let Action::Box(v) = trained
            .act(&[*row], ActMode::Deterministic, &mut rng)
            .unwrap()
        else {
            panic!("a Box action")
        };
        assert!((v[0] as f32 - a).abs() < 1e-6, "{} vs {a}", v[0]);
        assert!((-1.0..=1.0).contains(a), "clipped to the bounds: {a}");
    }
    // Its state is the actor: recorded and loaded back, it acts the same.
    let record = burn_policy.state().into_record();
    let mut loaded = burn_policy.clone().load_record(record);
    let again = critic::tensor::to_f32s(loaded.action(obs.clone(), true).0);
    assert_eq!(again, actions);
    // Sampled actions differ from the mean and repeat for one seed.
    let sampled =
        |seed| critic::tensor::to_f32s(trained.to_burn(seed).action(obs.clone(), false).0);
    assert_eq!(sampled(7), sampled(7));
    assert_ne!(sampled(7), actions);
}
