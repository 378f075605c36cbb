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
use crate::device::Backend;
use crate::nn::{ActorConfig, CriticConfig};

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
    /// Adam learning rate of the policy network (constant).
    pub policy_lr: f64,
    /// Adam learning rate of the value network (constant).
    pub value_lr: f64,
    /// Adam epsilon (PyTorch's 1e-8; Burn's default is 1e-5).
    pub adam_epsilon: f64,
    /// Global L2 norm each network's gradient is clipped to.
    pub max_grad_norm: f64,
    /// Normalise observations with a running mean and variance.
    pub normalize_observations: bool,
    /// Normalised observations are clipped to `[-obs_clip, obs_clip]`.
    pub obs_clip: f64,
    /// The algorithm and its own settings.
    pub algo: Algo,
    /// Policy network.
    pub actor: ActorConfig,
    /// Value network.
    pub critic: CriticConfig,
    /// Evaluate after every this many env steps, and at the end (0: never).
    pub eval_every: u64,
    /// Deterministic episodes per evaluation.
    pub eval_episodes: usize,
    /// Save a checkpoint after every this many env steps (0: only at the end).
    pub checkpoint_every: u64,
    /// Backend to compute on.
    pub device: Backend,
    /// Threads for the CPU backend's kernels. One is fastest for the paper's `[64, 64]`
    /// networks at batch 2048: thread hand-offs cost more than they save
    /// (`cargo bench --bench vpg_update`). Larger networks may gain from more.
    pub cpu_threads: usize,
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
            adam_epsilon: 1e-8,
            max_grad_norm: 1.0,
            normalize_observations: true,
            obs_clip: 10.0,
            algo: Algo::Vpg(Vpg::default()),
            actor: ActorConfig::default(),
            critic: CriticConfig::default(),
            eval_every: 20_000,
            eval_episodes: 5,
            checkpoint_every: 100_000,
            device: Backend::Flex,
            cpu_threads: 1,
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
        let id = critic_envs::resolve_id(env);
        let mut config = match crate::presets::find(algo, id) {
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

    /// The config as TOML, every key written out.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises to TOML")
    }

    /// Transitions per iteration.
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// Iterations the run takes: `total_steps` rounded up to whole batches.
    pub fn iterations(&self) -> u64 {
        self.total_steps.div_ceil(self.batch_size() as u64)
    }

    /// Checks every value, with a message that says what is allowed.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if self.env.is_empty() {
            return bad("env must name an env, like `Pendulum-v1`".into());
        }
        if self.num_envs == 0 || self.num_steps == 0 {
            return bad(format!(
                "num_envs and num_steps must be at least 1 (got {} and {}; the paper uses 16 and 128)",
                self.num_envs, self.num_steps
            ));
        }
        if self.total_steps == 0 {
            return bad("total_steps must be at least 1".into());
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return bad(format!("gamma must lie in (0, 1] (got {})", self.gamma));
        }
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return bad(format!(
                "gae_lambda must lie in [0, 1] (got {})",
                self.gae_lambda
            ));
        }
        for (name, v) in [
            ("policy_lr", self.policy_lr),
            ("value_lr", self.value_lr),
            ("adam_epsilon", self.adam_epsilon),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(format!("{name} must be a positive number (got {v})"));
            }
        }
        if self.max_grad_norm.is_nan() || self.max_grad_norm <= 0.0 {
            return bad(format!(
                "max_grad_norm must be positive (got {})",
                self.max_grad_norm
            ));
        }
        if self.obs_clip.is_nan() || self.obs_clip <= 0.0 {
            return bad(format!("obs_clip must be positive (got {})", self.obs_clip));
        }
        if self.actor.hidden.contains(&0) || self.critic.hidden.contains(&0) {
            return bad("hidden layer widths must be at least 1".into());
        }
        if !self.actor.log_std_init.is_finite() {
            return bad("actor.log_std_init must be finite".into());
        }
        if self.eval_every > 0 && self.eval_episodes == 0 {
            return bad(
                "eval_episodes must be at least 1 when eval_every is set (0 turns evaluation off)"
                    .into(),
            );
        }
        self.algo
            .validate(self.batch_size())
            .map_err(ConfigError::Invalid)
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
}
