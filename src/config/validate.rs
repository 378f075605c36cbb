//! The limits of a config and [`TrainConfig::validate`]: every value checked, with a message that
//! says what is allowed.

use super::{ConfigError, TrainConfig};
use crate::algo::Algo;

/// The most parallel envs a run may have.
pub const MAX_NUM_ENVS: usize = 1024;
/// The largest batch (`num_envs * num_steps`) a run may have.
pub const MAX_BATCH_SIZE: usize = 1 << 22;
/// The most kernel threads a run may ask for.
pub const MAX_CPU_THREADS: usize = 256;
/// The most env threads a run may ask for.
pub const MAX_ENV_THREADS: usize = 256;
/// Evaluation episodes of an env without a time limit are cut after this many steps, unless
/// `eval_max_episode_steps` says otherwise.
pub const DEFAULT_EVAL_MAX_EPISODE_STEPS: usize = 10_000;
/// The most evaluation episodes a run (`eval_episodes`) or `critic --evaluate --episodes`
/// may ask for.
pub const MAX_EVAL_EPISODES: usize = 100_000;
/// The longest evaluation episode cap (`eval_max_episode_steps`) a run may set.
pub const MAX_EVAL_EPISODE_STEPS: usize = 100_000_000;
/// The most parameters actor and critic may have together (a `[64, 64]` pair on Hopper has
/// about 10,000): more would not fit a machine's memory with Adam's moments.
pub const MAX_PARAMETERS: u64 = 100_000_000;
/// Actor's `log_std_init` must lie in this range (a standard deviation of about 5e-5 to 7.4).
pub const LOG_STD_INIT_RANGE: std::ops::RangeInclusive<f64> = -10.0..=2.0;

impl TrainConfig {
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
        if self.num_envs > MAX_NUM_ENVS {
            return bad(format!(
                "num_envs must be at most {MAX_NUM_ENVS} (got {}; the paper uses 16)",
                self.num_envs
            ));
        }
        if self.num_envs.saturating_mul(self.num_steps) > MAX_BATCH_SIZE {
            return bad(format!(
                "the batch num_envs * num_steps must be at most {MAX_BATCH_SIZE} (got {} * {}; \
                 the paper uses 16 * 128 = 2048)",
                self.num_envs, self.num_steps
            ));
        }
        if self.cpu_threads > MAX_CPU_THREADS {
            return bad(format!(
                "cpu_threads must be at most {MAX_CPU_THREADS} (got {}; 0 means one per core, \
                 1 is fastest for the paper's networks)",
                self.cpu_threads
            ));
        }
        if self.env_threads > MAX_ENV_THREADS {
            return bad(format!(
                "env_threads must be at most {MAX_ENV_THREADS} (got {}; 0 means one per core, \
                 1 steps the envs in the training thread)",
                self.env_threads
            ));
        }
        for (name, v) in [
            ("seed", self.seed),
            ("total_steps", self.total_steps),
            ("eval_every", self.eval_every),
            ("checkpoint_every", self.checkpoint_every),
        ] {
            if v > i64::MAX as u64 {
                return bad(format!(
                    "{name} must be at most {} (TOML integers are 64-bit signed; got {v})",
                    i64::MAX
                ));
            }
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
        for (key, optimizer) in [
            ("policy_optimizer", &self.policy_optimizer),
            ("value_optimizer", &self.value_optimizer),
        ] {
            if let Some(problem) = optimizer.problem(key) {
                return bad(problem);
            }
        }
        if self.anneal_lr
            && !matches!(
                self.lr_schedule,
                super::LrSchedule::Constant | super::LrSchedule::Linear
            )
        {
            return bad(
                "anneal_lr = true is lr_schedule = \"linear\"; it cannot be combined with \
                 another lr_schedule (set anneal_lr = false)"
                    .into(),
            );
        }
        if self.max_grad_norm.is_nan() || self.max_grad_norm <= 0.0 {
            return bad(format!(
                "max_grad_norm must be positive (got {})",
                self.max_grad_norm
            ));
        }
        if !(self.obs_clip > 0.0 && self.obs_clip.is_finite()) {
            return bad(format!(
                "obs_clip must be a finite positive number (got {}; the paper uses 10, and a \
                 large value such as 1e6 clips nothing in practice)",
                self.obs_clip
            ));
        }
        if !(self.entropy_coef >= 0.0 && self.entropy_coef.is_finite()) {
            return bad(format!(
                "entropy_coef must be a finite number of at least 0 (got {}; the paper uses 0, \
                 CleanRL's PPO 0 for MuJoCo and 0.01 for Atari)",
                self.entropy_coef
            ));
        }
        if self.actor.hidden.contains(&0) || self.critic.hidden.contains(&0) {
            return bad("hidden layer widths must be at least 1".into());
        }
        // Weights between the hidden layers (the input and output layers' sizes are the env's,
        // checked when the networks are built).
        let inner = |h: &[usize]| {
            h.windows(2)
                .map(|w| (w[0] as u64).saturating_mul(w[1] as u64))
                .fold(0u64, u64::saturating_add)
        };
        let parameters = inner(&self.actor.hidden).saturating_add(inner(&self.critic.hidden));
        let widest = self.actor.hidden.iter().chain(&self.critic.hidden).max();
        if parameters > MAX_PARAMETERS || widest.is_some_and(|w| *w as u64 > MAX_PARAMETERS) {
            return bad(format!(
                "actor.hidden {:?} and critic.hidden {:?} would have more than {MAX_PARAMETERS} \
                 parameters; the paper uses [64, 64] for both",
                self.actor.hidden, self.critic.hidden
            ));
        }
        if self.eval_episodes > MAX_EVAL_EPISODES {
            return bad(format!(
                "eval_episodes must be at most {MAX_EVAL_EPISODES} (got {}; 10 is usual)",
                self.eval_episodes
            ));
        }
        if self.eval_max_episode_steps > MAX_EVAL_EPISODE_STEPS {
            return bad(format!(
                "eval_max_episode_steps must be at most {MAX_EVAL_EPISODE_STEPS} (got {})",
                self.eval_max_episode_steps
            ));
        }
        if !LOG_STD_INIT_RANGE.contains(&self.actor.log_std_init) {
            return bad(format!(
                "actor.log_std_init must lie in [{}, {}] (got {}; the paper uses -0.5)",
                LOG_STD_INIT_RANGE.start(),
                LOG_STD_INIT_RANGE.end(),
                self.actor.log_std_init
            ));
        }
        if self.eval_every > 0 && self.eval_episodes == 0 {
            return bad(
                "eval_episodes must be at least 1 when eval_every is set (0 turns evaluation off)"
                    .into(),
            );
        }
        self.device
            .check_compiled()
            .map_err(|e| ConfigError::Invalid(e.to_string()))?;
        self.algo
            .validate(self.batch_size())
            .map_err(ConfigError::Invalid)?;
        if self.normalize_advantages {
            let batch = self.batch_size();
            let smallest = match &self.algo {
                Algo::Vpg(_) | Algo::Custom(_) => batch,
                Algo::Ppo(p) if batch.is_multiple_of(p.minibatch_size) => p.minibatch_size,
                Algo::Ppo(p) => (batch % p.minibatch_size).min(p.minibatch_size),
            };
            if smallest < 2 {
                return bad(format!(
                    "normalize_advantages needs at least 2 advantages in every batch it \
                     normalises, but {} has one of {smallest} (batch {batch}): change \
                     num_envs, num_steps or algo.minibatch_size, or turn it off",
                    match &self.algo {
                        Algo::Vpg(_) | Algo::Custom(_) => "the batch",
                        Algo::Ppo(_) => "a minibatch",
                    }
                ));
            }
        }
        Ok(())
    }
}
