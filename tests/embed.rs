//! critic as a library inside another Burn project: a user's own env, a config, the trainer.
//!
//! The env here is an infinite-horizon task cut by a time limit: reward 1 every step, never
//! terminated, truncated after 20 steps, and an observation that does not tell time. Its true
//! value is `1 / (1 - gamma)` in every state. A learner that treats the time-limit cut as a
//! real ending (no bootstrap from the final observation) converges to a much lower value, so
//! this test only passes with truncation bootstrapping.

use burn::tensor::{Device, Tensor, TensorData};
use critic::algo::{Algo, Vpg};
use critic::envs::wrappers::TimeLimit;
use critic::envs::{Action, BoxSpace, Env, EnvError, Info, Reset, Space, Step, VecEnv};
use critic::{TrainConfig, Trainer};

struct Forever {
    obs: Space,
    act: Space,
}

impl Forever {
    fn new() -> Self {
        Self {
            obs: Space::Box(BoxSpace::uniform(-1.0, 1.0, 1)),
            act: Space::Box(BoxSpace::uniform(-1.0, 1.0, 1)),
        }
    }
}

impl Env for Forever {
    fn id(&self) -> &str {
        "Forever"
    }
    fn observation_space(&self) -> &Space {
        &self.obs
    }
    fn action_space(&self) -> &Space {
        &self.act
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<Reset, EnvError> {
        Ok(Reset {
            obs: vec![0.5],
            info: Info::default(),
        })
    }
    fn step(&mut self, _action: &Action) -> Result<Step, EnvError> {
        Ok(Step {
            obs: vec![0.5],
            reward: 1.0,
            terminated: false,
            truncated: false,
            info: Info::default(),
        })
    }
}

#[test]
fn the_critic_learns_the_infinite_horizon_value_through_time_limit_cuts() {
    let gamma = 0.9;
    let config = TrainConfig {
        env: "Forever".into(),
        gamma,
        num_envs: 4,
        num_steps: 32,
        total_steps: 4 * 32 * 40,
        value_lr: 1e-2,
        algo: Algo::Vpg(Vpg { value_steps: 50 }),
        ..TrainConfig::default()
    };
    let envs: Vec<Box<dyn Env>> = (0..config.num_envs)
        .map(|_| Box::new(TimeLimit::new(Forever::new(), 20)) as Box<dyn Env>)
        .collect();
    let device = Device::flex();
    let mut trainer = Trainer::builder(config)
        .envs(VecEnv::new(envs).unwrap())
        .build()
        .unwrap();
    trainer.train(|_| {}).unwrap();

    // The normaliser maps the constant observation to 0.
    let obs = Tensor::<2>::from_data(TensorData::new(vec![0.0f32], [1, 1]), &device.autodiff());
    let value = trainer.agent().critic.forward(obs).into_scalar::<f32>() as f64;
    let truth = 1.0 / (1.0 - gamma);
    assert!(
        (value - truth).abs() < 0.5,
        "V = {value}, true value {truth} (about 5.6 without truncation bootstrapping)"
    );
}
