//! One typed configuration per run, with the paper's hyperparameters as defaults.
//!
//! A config is read from TOML (unknown keys are errors, missing keys take the defaults below),
//! validated, and saved into the run folder as `config.toml`. The defaults are the paper's
//! table (Appendix A): 16 envs x 128 steps, gamma 0.99, GAE lambda 0.95, Adam (eps 1e-8) at a
//! constant 3e-4, global gradient clipping at 1.0, observation normalisation on, advantage and
//! reward normalisation off, no entropy bonus, `[64, 64]` tanh networks.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::algo::{Algo, Ppo, Vpg};
use crate::device::DeviceSpec;
use crate::nn::{ActorConfig, CriticConfig};

mod compare;
mod networks;
mod optimizer;
pub mod presets;
mod validate;

pub use compare::{first_difference, value_of};
pub use networks::Networks;
pub(crate) use networks::name_of as networks_name_of;
pub use optimizer::{LrSchedule, OptimizerChoice, OptimizerConfig, OptimizerName};
pub use validate::{
    DEFAULT_EVAL_MAX_EPISODE_STEPS, LOG_STD_INIT_RANGE, MAX_BATCH_SIZE, MAX_CPU_THREADS,
    MAX_ENV_THREADS, MAX_EVAL_EPISODE_STEPS, MAX_EVAL_EPISODES, MAX_NUM_ENVS, MAX_PARAMETERS,
};

/// Keys that every version of critic has written into a run's `config.toml`.
pub const WRITTEN_KEYS: [&str; 6] = [
    "env",
    "seed",
    "total_steps",
    "num_envs",
    "num_steps",
    "algo",
];

/// The keys that change only how fast a run goes, never what it computes: a resume may set
/// them otherwise than the run had them, and runs that differ only in them are the same run.
pub const SPEED_KEYS: [&str; 3] = ["env_threads", "overlap", "fused_kernels"];

/// Everything that defines a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Env name: a native id (`CartPole-v1`), a Gymnasium id, or a MuJoCo short name (`Walker2d`).
    pub env: String,
    /// Run seed: network initialisation, action sampling, minibatches and the envs' seeds.
    pub seed: u64,
    /// Env steps to train for (all envs together); rounded up to whole iterations.
    pub total_steps: u64,
    /// Parallel envs.
    pub num_envs: usize,
    /// Steps per env per iteration; the batch is `num_envs * num_steps`.
    pub num_steps: usize,
    /// Discount factor.
    pub gamma: f64,
    /// GAE lambda.
    pub gae_lambda: f64,
    /// Learning rate of the policy network (constant, unless `lr_schedule` or `anneal_lr`).
    pub policy_lr: f64,
    /// Learning rate of the value network (constant, unless `lr_schedule` or `anneal_lr`).
    pub value_lr: f64,
    /// Decay both learning rates linearly, as CleanRL does: iteration `i` (from 1) of `n`
    /// uses `(1 - (i - 1) / n) * lr`, the full rate at iteration 1 and `lr / n` at the last.
    /// It depends on the iteration counter alone, so a resumed run keeps the schedule (a
    /// resume that changes `total_steps` changes `n`, and the rates from then on). Off in the
    /// paper. The same as `lr_schedule = "linear"`, the older spelling.
    pub anneal_lr: bool,
    /// How both learning rates change over the run ([`LrSchedule`]): `constant` (the paper's),
    /// `linear`, `cosine`, or `{ custom = "NAME" }` for a function given to
    /// [`crate::TrainerBuilder::lr_schedule`].
    pub lr_schedule: LrSchedule,
    /// Adam epsilon of both optimizers (PyTorch's 1e-8; Burn's default is 1e-5).
    pub adam_epsilon: f64,
    /// The policy network's optimizer ([`OptimizerConfig`]: Adam or AdamW, betas, weight decay).
    pub policy_optimizer: OptimizerConfig,
    /// The value network's optimizer.
    pub value_optimizer: OptimizerConfig,
    /// Global L2 norm each network's gradient is clipped to.
    pub max_grad_norm: f64,
    /// Normalise observations with a running mean and variance.
    pub normalize_observations: bool,
    /// Normalised observations are clipped to `[-obs_clip, obs_clip]`.
    pub obs_clip: f64,
    /// Normalise the advantages the policy loss uses, as CleanRL does:
    /// `(A - mean(A)) / (std(A) + 1e-8)` with the unbiased standard deviation, over each
    /// minibatch for PPO and over the whole batch for VPG's policy step. The value targets
    /// `R = A + V_old` are left as they are. Off in the paper.
    pub normalize_advantages: bool,
    /// Scale the rewards training sees as Gymnasium's `NormalizeReward`: each env keeps a
    /// discounted return `G = G * gamma * (1 - terminated) + r`, and rewards are divided by
    /// `sqrt(var + 1e-8)` of a running variance of the `G`s (shared by the envs, updated each
    /// step); see [`crate::train::reward_norm`]. The logged episode returns stay raw; the state is
    /// saved in checkpoints. The critic then predicts scaled returns, so the value-estimation
    /// error of evaluations (raw discounted return minus `V(s0)`) is no longer on one scale.
    /// Off in the paper.
    pub normalize_rewards: bool,
    /// Weight of the entropy bonus: the policy loss is less `entropy_coef` times the policy's
    /// mean entropy (the Gaussian's, from its state-independent log-std; the categorical's
    /// on discrete envs), for VPG's policy step and each PPO minibatch. 0 in the paper.
    pub entropy_coef: f64,
    /// The algorithm and its own settings.
    pub algo: Algo,
    /// Policy network.
    pub actor: ActorConfig,
    /// Value network.
    pub critic: CriticConfig,
    /// Which networks the run trains: `"mlp"`, critic's of `actor` and `critic`, or
    /// `{ custom = "NAME" }`, networks of your own ([`Networks`]); then config.toml has no
    /// `[actor]` or `[critic]`.
    pub networks: Networks,
    /// Evaluate after every this many env steps, and at the end (0: never).
    pub eval_every: u64,
    /// Deterministic episodes per evaluation.
    pub eval_episodes: usize,
    /// An evaluation episode is cut after this many steps (0: the env's time limit, or
    /// 10,000 steps when it has none), so that a policy that never ends an episode cannot
    /// hang the run.
    pub eval_max_episode_steps: usize,
    /// Save a checkpoint after every this many env steps (0: only at the end).
    pub checkpoint_every: u64,
    /// Write a TensorBoard event file into the run folder (every `progress.csv` column as a
    /// scalar against env steps, and this config as text).
    pub tensorboard: bool,
    /// The backend and device to compute on.
    pub device: DeviceSpec,
    /// Threads for the CPU backend's kernels (0: one per core; at most
    /// [`MAX_CPU_THREADS`]). One is fastest for the paper's `[64, 64]` networks at batch 2048:
    /// thread hand-offs cost more than they save (`cargo bench --bench vpg_update`). Larger
    /// networks may gain from more.
    pub cpu_threads: usize,
    /// Threads the envs step on (0: one per core; 1: in the training thread, one env after
    /// the other; at most [`MAX_ENV_THREADS`], and never more than `num_envs` are started).
    /// The run is the same, bit for bit, for any value: it only changes the speed, so a resume
    /// may change it. Gymnasium (Python) envs always step in the training thread.
    pub env_threads: usize,
    /// Run the critic's steps of each iteration on a thread of their own while the next
    /// iteration's rollout is collected (the rollout needs only the actor, and the advantages
    /// are fixed before the update). The run is the same, bit for bit, either way; off runs
    /// the same steps one after the other. A resume may change it.
    pub overlap: bool,
    /// Take the gradients of critic's built-in networks on flex from its fused kernels
    /// (`critic::flex`: hand-derived, the same bits as Burn's autodiff, and faster).
    /// Off, they go through Burn's autodiff of the losses in `critic::algo` (src/algo/), as
    /// networks of your own always do: turn it off to try a loss you changed there. The run is
    /// the same, bit for bit, either way, so a resume may change it.
    pub fused_kernels: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            env: "Pendulum-v1".into(),
            seed: 1,
            total_steps: 1_000_000,
            num_envs: 16,
            num_steps: 128,
            gamma: 0.99,
            gae_lambda: 0.95,
            policy_lr: 3e-4,
            value_lr: 3e-4,
            anneal_lr: false,
            lr_schedule: LrSchedule::Constant,
            adam_epsilon: 1e-8,
            policy_optimizer: OptimizerConfig::default(),
            value_optimizer: OptimizerConfig::default(),
            max_grad_norm: 1.0,
            normalize_observations: true,
            obs_clip: 10.0,
            normalize_advantages: false,
            normalize_rewards: false,
            entropy_coef: 0.0,
            algo: Algo::Vpg(Vpg::default()),
            actor: ActorConfig::default(),
            critic: CriticConfig::default(),
            networks: Networks::Mlp,
            eval_every: 20_000,
            eval_episodes: 5,
            eval_max_episode_steps: 0,
            checkpoint_every: 100_000,
            tensorboard: true,
            device: DeviceSpec::Flex,
            cpu_threads: 1,
            env_threads: 0,
            overlap: true,
            fused_kernels: true,
        }
    }
}

/// A config that could not be read or is not valid.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML is malformed, has an unknown key or a value of the wrong type.
    #[error("invalid config {origin}: {message}")]
    Parse {
        /// The file, or `preset NAME`.
        origin: String,
        /// The TOML parser's message, with the line and key.
        message: String,
    },
    /// A value is out of its allowed range.
    #[error("invalid config: {0}")]
    Invalid(String),
}

impl TrainConfig {
    /// The paper's defaults for `algo` on `env`, with the preset from `configs/` where there
    /// is one (per-task learning rates, budgets for the toy envs).
    pub fn preset(algo: &str, env: &str) -> Result<Self, ConfigError> {
        // `gym:Hopper` gets Hopper's preset too: the task is the same.
        let id = critic_envs::task_id(env);
        let mut config = match presets::find(algo, &id) {
            Some(text) => Self::from_toml(text, &format!("preset configs/{algo}/{id}.toml"))?,
            None => Self {
                algo: default_algo(algo)?,
                ..Self::default()
            },
        };
        config.env = env.to_string();
        Ok(config)
    }

    /// Parses TOML; `origin` names the source in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.into(),
            message: e.to_string(),
        })
    }

    /// Reads a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Reads a config that critic wrote (a run's or a checkpoint's `config.toml`): it must
    /// have the keys every version of critic writes ([`WRITTEN_KEYS`]), so that an emptied or
    /// cut-short file is an error naming the key, never read as defaults. (A checkpoint's
    /// `checksums.json` catches any other change to the file.)
    pub fn load_complete(path: &Path) -> Result<Self, ConfigError> {
        let config = Self::load(path)?;
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let found: toml::Table = toml::from_str(&text).map_err(|e| {
            ConfigError::Invalid(format!("{} is not valid TOML: {e}", path.display()))
        })?;
        if let Some(key) = WRITTEN_KEYS.iter().find(|k| !found.contains_key(**k)) {
            return Err(ConfigError::Invalid(format!(
                "{} has no `{key}`: critic writes every key into a run's config, so the file \
                 is empty, cut short or edited (restore it from a copy)",
                path.display()
            )));
        }
        Ok(config)
    }

    /// The config as TOML, every key written out (but `[actor]` and `[critic]` where the
    /// networks are your own: they would describe networks the run never built).
    pub fn to_toml(&self) -> String {
        let text = toml::to_string_pretty(self).expect("config serialises to TOML");
        match self.networks {
            Networks::Mlp => text,
            Networks::Custom(_) => networks::without_mlp_tables(&text),
        }
    }

    /// Transitions per iteration.
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// Kernel threads to start: `cpu_threads`, or one per core when it is 0.
    pub fn kernel_threads(&self) -> usize {
        match self.cpu_threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        }
    }

    /// The step cap of an evaluation episode on an env with time limit `time_limit`.
    pub fn eval_step_cap(&self, time_limit: Option<usize>) -> usize {
        match self.eval_max_episode_steps {
            0 => time_limit.unwrap_or(DEFAULT_EVAL_MAX_EPISODE_STEPS),
            n => n,
        }
    }

    /// Iterations the run takes: `total_steps` rounded up to whole batches.
    pub fn iterations(&self) -> u64 {
        self.total_steps.div_ceil(self.batch_size() as u64)
    }

    /// This config on the env `env` (Burn's builder style, beside the serde config).
    pub fn with_env(self, env: &str) -> Self {
        Self {
            env: env.to_string(),
            ..self
        }
    }

    /// This config with the run seed `seed`.
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// This config training `total_steps` env steps.
    pub fn with_total_steps(self, total_steps: u64) -> Self {
        Self {
            total_steps,
            ..self
        }
    }

    /// This config with the algorithm `algo` (`Vpg::new().with_value_steps(100)`, `Ppo::new()`).
    pub fn with_algo(self, algo: impl Into<Algo>) -> Self {
        Self {
            algo: algo.into(),
            ..self
        }
    }

    /// This config with `policy_optimizer` for the policy network.
    pub fn with_policy_optimizer(self, policy_optimizer: OptimizerConfig) -> Self {
        Self {
            policy_optimizer,
            ..self
        }
    }

    /// This config with `value_optimizer` for the value network.
    pub fn with_value_optimizer(self, value_optimizer: OptimizerConfig) -> Self {
        Self {
            value_optimizer,
            ..self
        }
    }

    /// This config with the learning-rate schedule `lr_schedule`.
    pub fn with_lr_schedule(self, lr_schedule: LrSchedule) -> Self {
        Self {
            lr_schedule,
            ..self
        }
    }

    /// The schedule the run follows: `lr_schedule`, or `linear` where `anneal_lr` says so.
    pub fn schedule(&self) -> LrSchedule {
        match (&self.lr_schedule, self.anneal_lr) {
            (LrSchedule::Constant, true) => LrSchedule::Linear,
            (schedule, _) => schedule.clone(),
        }
    }

    /// The learning rates `(policy, value)` of iteration `iteration` (1-based): `policy_lr`
    /// and `value_lr` times the schedule's factor ([`TrainConfig::schedule`]); with a custom
    /// schedule, the rates as set (the trainer applies the function's factor).
    pub fn learning_rates(&self, iteration: u64) -> (f64, f64) {
        self.learning_rates_with(iteration, |_, _| 1.0)
    }

    /// [`TrainConfig::learning_rates`], with `custom` computing the factor of a custom
    /// schedule from the iteration and the run's iterations.
    pub fn learning_rates_with(
        &self,
        iteration: u64,
        custom: impl Fn(u64, u64) -> f64,
    ) -> (f64, f64) {
        let n = self.iterations();
        let frac = match self.schedule() {
            // The constant rates as set, not multiplied by 1.
            LrSchedule::Constant => return (self.policy_lr, self.value_lr),
            // CleanRL's formula as it was (`1 - (i - 1) / n` times the rate).
            LrSchedule::Linear => 1.0 - (iteration.saturating_sub(1)) as f64 / n as f64,
            LrSchedule::Custom(_) => custom(iteration, n),
            schedule => schedule.factor(iteration, n).unwrap_or(1.0),
        };
        (frac * self.policy_lr, frac * self.value_lr)
    }
}

/// The default settings of the algorithm called `name`.
pub fn default_algo(name: &str) -> Result<Algo, ConfigError> {
    match name {
        "vpg" => Ok(Algo::Vpg(Vpg::default())),
        "ppo" => Ok(Algo::Ppo(Ppo::default())),
        other => Err(ConfigError::Invalid(format!(
            "unknown algo `{other}`; known algos: vpg, ppo"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A config built in code with any size at its largest is refused by `validate`, so that
    /// nothing later (`to_toml`, an allocation) meets it.
    #[test]
    fn every_size_at_its_largest_is_refused() {
        let huge = usize::MAX;
        let cases: Vec<(&str, Box<dyn Fn(&mut TrainConfig)>)> = vec![
            ("num_envs", Box::new(|c| c.num_envs = huge)),
            ("num_steps", Box::new(|c| c.num_steps = huge)),
            ("eval_episodes", Box::new(|c| c.eval_episodes = huge)),
            (
                "eval_max_episode_steps",
                Box::new(|c| c.eval_max_episode_steps = huge),
            ),
            ("cpu_threads", Box::new(|c| c.cpu_threads = huge)),
            ("env_threads", Box::new(|c| c.env_threads = huge)),
            ("actor.hidden", Box::new(|c| c.actor.hidden = vec![huge])),
            (
                "critic.hidden",
                Box::new(|c| c.critic.hidden = vec![64, huge]),
            ),
            (
                "value_steps",
                Box::new(|c| c.algo = Algo::Vpg(crate::Vpg { value_steps: huge })),
            ),
            (
                "epochs",
                Box::new(|c| {
                    c.algo = Algo::Ppo(crate::Ppo {
                        epochs: huge,
                        ..Default::default()
                    })
                }),
            ),
            (
                "minibatch_size",
                Box::new(|c| {
                    c.algo = Algo::Ppo(crate::Ppo {
                        minibatch_size: huge,
                        ..Default::default()
                    })
                }),
            ),
        ];
        for (key, set) in cases {
            let mut config = TrainConfig {
                env: "CartPole-v1".into(),
                ..TrainConfig::default()
            };
            set(&mut config);
            assert!(
                config.validate().is_err(),
                "{key} = usize::MAX was accepted"
            );
        }
    }

    #[test]
    fn defaults_are_the_papers_table() {
        let c = TrainConfig::default();
        assert_eq!((c.num_envs, c.num_steps, c.batch_size()), (16, 128, 2048));
        assert_eq!(
            (c.gamma, c.gae_lambda, c.max_grad_norm, c.adam_epsilon),
            (0.99, 0.95, 1.0, 1e-8)
        );
        assert_eq!((c.policy_lr, c.value_lr), (3e-4, 3e-4));
        assert_eq!(c.actor.hidden, vec![64, 64]);
        assert_eq!(c.actor.log_std_init, -0.5);
        assert_eq!(
            Ppo::default(),
            Ppo {
                epochs: 10,
                minibatch_size: 64,
                clip_epsilon: 0.2
            }
        );
        assert!(c.normalize_observations);
        assert!(!c.normalize_advantages);
        assert_eq!(c.entropy_coef, 0.0);
        assert!(!c.anneal_lr);
        assert!(!c.normalize_rewards);
        assert_eq!(c.learning_rates(1), (3e-4, 3e-4));
        assert_eq!(c.learning_rates(400), (3e-4, 3e-4));
        c.validate().unwrap();
    }

    #[test]
    fn toml_round_trips_and_partial_files_take_defaults() {
        let c = TrainConfig {
            algo: Algo::Ppo(Ppo::default()),
            seed: 7,
            ..Default::default()
        };
        assert_eq!(TrainConfig::from_toml(&c.to_toml(), "test").unwrap(), c);
        let partial = TrainConfig::from_toml(
            "env = \"CartPole-v1\"\n[algo]\nname = \"vpg\"\nvalue_steps = 3\n",
            "t",
        )
        .unwrap();
        assert_eq!(partial.algo, Algo::Vpg(Vpg { value_steps: 3 }));
        assert_eq!(partial.num_envs, 16);
    }

    #[test]
    fn differences_name_the_key() {
        let a = TrainConfig::default();
        let b = TrainConfig {
            algo: Algo::Vpg(Vpg { value_steps: 10 }),
            total_steps: 5,
            ..Default::default()
        };
        assert_eq!(
            first_difference(&a, &b, &[]).as_deref(),
            Some("algo.value_steps")
        );
        assert_eq!(
            first_difference(&a, &b, &["total_steps"]).as_deref(),
            Some("algo.value_steps")
        );
        assert_eq!(value_of(&b, "algo.value_steps"), "10");
        let c = TrainConfig {
            total_steps: 5,
            ..Default::default()
        };
        assert_eq!(first_difference(&a, &c, &["total_steps"]), None);
        assert_eq!(
            first_difference(&a, &c, &[]).as_deref(),
            Some("total_steps")
        );
    }

    #[test]
    fn partial_network_tables_take_the_defaults() {
        let c = TrainConfig::from_toml("[actor]\nhidden = [32]\n[critic]\n", "t").unwrap();
        assert_eq!(c.actor.hidden, vec![32]);
        assert_eq!(c.actor.log_std_init, -0.5);
        assert_eq!(c.critic.hidden, vec![64, 64]);
    }

    #[test]
    fn values_that_would_break_a_run_are_refused() {
        let cases: Vec<(TrainConfig, &str)> = vec![
            (
                TrainConfig {
                    actor: ActorConfig {
                        log_std_init: 100.0,
                        ..Default::default()
                    },
                    ..Default::default()
                },
                "log_std_init must lie in",
            ),
            (
                TrainConfig {
                    obs_clip: f64::INFINITY,
                    ..Default::default()
                },
                "obs_clip must be a finite",
            ),
            (
                TrainConfig {
                    cpu_threads: 100_000,
                    ..Default::default()
                },
                "cpu_threads must be at most",
            ),
            (
                TrainConfig {
                    env_threads: 1000,
                    ..Default::default()
                },
                "env_threads must be at most 256",
            ),
            (
                TrainConfig {
                    num_envs: 100_000,
                    ..Default::default()
                },
                "num_envs must be at most",
            ),
            (
                TrainConfig {
                    num_envs: 1024,
                    num_steps: 1 << 20,
                    ..Default::default()
                },
                "batch num_envs * num_steps",
            ),
            (
                TrainConfig {
                    seed: u64::MAX,
                    ..Default::default()
                },
                "seed must be at most",
            ),
            (
                TrainConfig {
                    entropy_coef: -0.01,
                    ..Default::default()
                },
                "entropy_coef must be a finite number of at least 0",
            ),
            (
                TrainConfig {
                    entropy_coef: f64::NAN,
                    ..Default::default()
                },
                "entropy_coef must be",
            ),
        ];
        for (c, want) in cases {
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(want), "{err}");
        }
        let auto = TrainConfig {
            cpu_threads: 0,
            ..Default::default()
        };
        auto.validate().unwrap();
        assert!(auto.kernel_threads() >= 1);
        assert_eq!(TrainConfig::default().eval_step_cap(None), 10_000);
        assert_eq!(TrainConfig::default().eval_step_cap(Some(1000)), 1000);
    }

    mod round_trip {
        use proptest::prelude::*;

        use super::*;

        fn algo() -> impl Strategy<Value = Algo> {
            prop_oneof![
                (1usize..500).prop_map(|k| Algo::Vpg(Vpg { value_steps: k })),
                (1usize..20, 1usize..32, 0.01f64..0.99).prop_map(|(e, m, c)| Algo::Ppo(Ppo {
                    epochs: e,
                    minibatch_size: m,
                    clip_epsilon: c
                })),
            ]
        }

        proptest! {
            /// Any valid config survives `to_toml` and `from_toml` unchanged, floats bit for bit.
            #[test]
            fn any_valid_config_round_trips_through_toml(
                seed in 0u64..=i64::MAX as u64,
                total_steps in 1u64..=i64::MAX as u64,
                num_envs in 1usize..=64,
                num_steps in 32usize..=512,
                gamma in 1e-6f64..=1.0,
                gae_lambda in 0.0f64..=1.0,
                lrs in (1e-9f64..1.0, 1e-9f64..1.0, 1e-12f64..1e-3),
                max_grad_norm in 1e-6f64..1e6,
                obs_clip in 1e-3f64..1e9,
                normalize_observations: bool,
                normalize_advantages: bool,
                normalize_rewards: bool,
                anneal_lr: bool,
                entropy_coef in 0.0f64..1.0,
                algo in algo(),
                hidden in proptest::collection::vec(1usize..300, 0..4),
                log_std_init in -10.0f64..=2.0,
                every in (0u64..1u64 << 40, 1usize..20, 0usize..100_000, 0u64..1u64 << 40),
                cpu_threads in 0usize..=MAX_CPU_THREADS,
                env_threads in 0usize..=MAX_ENV_THREADS,
                overlap: bool,
                tensorboard: bool,
            ) {
                let c = TrainConfig {
                    env: "CartPole-v1".into(),
                    seed,
                    total_steps,
                    num_envs,
                    num_steps,
                    gamma,
                    gae_lambda,
                    policy_lr: lrs.0,
                    value_lr: lrs.1,
                    adam_epsilon: lrs.2,
                    lr_schedule: if overlap { LrSchedule::Cosine } else { LrSchedule::Constant },
                    policy_optimizer: OptimizerConfig::new().with_beta_2(0.99),
                    value_optimizer: OptimizerConfig::new()
                        .with_name(OptimizerName::AdamW)
                        .with_weight_decay(0.01),
                    max_grad_norm,
                    normalize_observations,
                    obs_clip,
                    normalize_advantages,
                    normalize_rewards,
                    anneal_lr,
                    entropy_coef,
                    algo,
                    actor: ActorConfig { hidden: hidden.clone(), log_std_init },
                    critic: CriticConfig { hidden },
                    networks: Networks::Mlp,
                    eval_every: every.0,
                    eval_episodes: every.1,
                    eval_max_episode_steps: every.2,
                    checkpoint_every: every.3,
                    tensorboard,
                    device: DeviceSpec::Flex,
                    cpu_threads,
                    env_threads,
                    overlap,
                    fused_kernels: overlap,
                };
                prop_assume!(c.validate().is_ok());
                let back = TrainConfig::from_toml(&c.to_toml(), "round trip").unwrap();
                prop_assert_eq!(back, c);
            }
        }
    }

    #[test]
    fn unknown_keys_are_errors_that_name_the_key() {
        for text in [
            "gama = 0.9",
            "[algo]\nname = \"vpg\"\nvalue_step = 3",
            "[actor]\nhiden = [3]",
        ] {
            let err = TrainConfig::from_toml(text, "f.toml")
                .unwrap_err()
                .to_string();
            assert!(err.contains("unknown field"), "{err}");
        }
    }

    #[test]
    fn bad_values_are_rejected_with_what_is_allowed() {
        let c = TrainConfig {
            gamma: 1.5,
            ..Default::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("gamma must lie in (0, 1]")
        );
        let c = TrainConfig {
            algo: Algo::Ppo(Ppo {
                minibatch_size: 5000,
                ..Default::default()
            }),
            ..Default::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("minibatch_size")
        );
        let c = TrainConfig {
            algo: Algo::Vpg(Vpg { value_steps: 0 }),
            ..Default::default()
        };
        assert!(c.validate().is_err());
    }

    #[test]
    fn annealed_learning_rates_fall_linearly_as_cleanrls() {
        // 4 iterations of 2048: lr * (1 - (i - 1) / 4).
        let c = TrainConfig {
            anneal_lr: true,
            policy_lr: 1e-3,
            value_lr: 2e-3,
            total_steps: 4 * 2048,
            ..Default::default()
        };
        assert_eq!(c.iterations(), 4);
        let rates: Vec<(f64, f64)> = (1..=4).map(|i| c.learning_rates(i)).collect();
        let want = [(1e-3, 2e-3), (7.5e-4, 1.5e-3), (5e-4, 1e-3), (2.5e-4, 5e-4)];
        for ((p, v), (wp, wv)) in rates.iter().zip(want) {
            assert!(
                (p - wp).abs() < 1e-18 && (v - wv).abs() < 1e-18,
                "{rates:?}"
            );
        }
        assert_eq!(
            c.learning_rates(1),
            (1e-3, 2e-3),
            "iteration 1 takes the full rate"
        );
    }

    #[test]
    fn advantage_normalisation_refuses_batches_of_one() {
        let with = |algo: Algo, num_envs: usize, num_steps: usize| TrainConfig {
            normalize_advantages: true,
            algo,
            num_envs,
            num_steps,
            ..Default::default()
        };
        let ppo = |minibatch_size| {
            Algo::Ppo(Ppo {
                minibatch_size,
                ..Default::default()
            })
        };
        for (c, ok) in [
            (with(Algo::Vpg(Vpg::default()), 16, 128), true),
            (with(Algo::Vpg(Vpg::default()), 1, 1), false),
            (with(ppo(64), 16, 128), true),
            (with(ppo(1), 16, 128), false),
            // 2049 = 32 * 64 + 1: the last minibatch holds one transition.
            (with(ppo(64), 1, 2049), false),
            (with(ppo(64), 1, 2050), true),
        ] {
            match c.validate() {
                Ok(()) => assert!(ok, "{:?} {}", c.algo, c.batch_size()),
                Err(e) => {
                    assert!(!ok, "{e}");
                    assert!(
                        e.to_string()
                            .contains("normalize_advantages needs at least 2")
                    );
                }
            }
        }
    }
}
