//! A trained policy loaded from a run folder, acting on raw observations.

use std::path::Path;

use burn::tensor::{Device, Tensor};
use critic_envs::{Action, Env, ObsNormalizer, Space};
use rand::Rng;
use rand::SeedableRng;

use crate::checkpoint::{self, ACTOR_FILE, CRITIC_FILE, NORMALIZER_FILE};
use crate::config::TrainConfig;
use crate::eval::{EvalStats, evaluate};
use crate::nn::{Actor, Critic};
use crate::tensor::rows_to_tensor;
use crate::trainer::TrainError;

/// How [`Policy::act`] chooses an action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActMode {
    /// The Gaussian mean, or the most likely discrete action.
    Deterministic,
    /// A sample from the policy's distribution.
    Sampled,
}

/// Actor, critic and frozen normaliser of a finished (or checkpointed) run.
pub struct Policy {
    actor: Actor,
    critic: Critic,
    normalizer: Option<ObsNormalizer>,
    action_space: Space,
    obs_dim: usize,
    device: Device,
}

impl Policy {
    /// Loads the policy saved in the run folder `dir`, onto `device` (a plain device).
    pub fn load(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        let config = TrainConfig::load(&dir.join("config.toml"))?;
        let spaces = checkpoint::load_spaces(dir)?;
        let obs_dim = spaces.observation.flat_dim();
        // Weights are overwritten by the file; the init only builds the architecture.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let actor = config.actor.init(obs_dim, &spaces.action, &mut rng, device);
        let critic = config.critic.init(obs_dim, &mut rng, device);
        let actor = checkpoint::load_module(actor, &dir.join(ACTOR_FILE))?;
        let critic = checkpoint::load_module(critic, &dir.join(CRITIC_FILE))?;
        let normalizer = if config.normalize_observations {
            let mut n = ObsNormalizer::load(&dir.join(NORMALIZER_FILE))?;
            if n.stats.dim() != obs_dim {
                return Err(TrainError::Io(format!(
                    "{} has statistics for {} values but the policy observes {obs_dim}",
                    dir.join(NORMALIZER_FILE).display(),
                    n.stats.dim()
                )));
            }
            n.set_frozen(true);
            Some(n)
        } else {
            None
        };
        Ok(Self {
            actor,
            critic,
            normalizer,
            action_space: spaces.action,
            obs_dim,
            device: device.clone(),
        })
    }

    /// The action space the policy acts in.
    pub fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn input(&self, obs: &[f64]) -> Result<Tensor<2>, TrainError> {
        if obs.len() != self.obs_dim {
            return Err(TrainError::Setup(format!(
                "the policy expects {} observation values, got {}",
                self.obs_dim,
                obs.len()
            )));
        }
        let mut obs = obs.to_vec();
        if let Some(n) = &self.normalizer {
            n.normalize(&mut obs);
        }
        Ok(rows_to_tensor(&obs, self.obs_dim, &self.device))
    }

    /// The action for one raw observation, clipped to the action bounds.
    pub fn act<R: Rng>(
        &self,
        obs: &[f64],
        mode: ActMode,
        rng: &mut R,
    ) -> Result<Action, TrainError> {
        let dist = self.actor.forward(self.input(obs)?);
        let action = match mode {
            ActMode::Deterministic => dist.mode().remove(0),
            ActMode::Sampled => dist.sample(rng).1.remove(0),
        };
        Ok(match (action, &self.action_space) {
            (Action::Box(a), Space::Box(b)) => Action::Box(b.clip(&a)),
            (a, _) => a,
        })
    }

    /// The critic's value of one raw observation.
    pub fn value(&self, obs: &[f64]) -> Result<f64, TrainError> {
        Ok(self.critic.forward(self.input(obs)?).into_scalar::<f32>() as f64)
    }

    /// Runs `episodes` deterministic episodes of `env` (episode `k` reset with `seed + k`), as
    /// the trainer's evaluation does; `gamma` discounts the value-estimation error.
    pub fn evaluate(
        &self,
        env: &mut dyn Env,
        episodes: usize,
        seed: u64,
        gamma: f64,
    ) -> Result<EvalStats, TrainError> {
        evaluate(
            env,
            &self.actor,
            &self.critic,
            self.normalizer.as_ref(),
            &self.device,
            episodes,
            seed,
            gamma,
        )
    }
}
