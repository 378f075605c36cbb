//! A trained policy loaded from a run folder, acting on raw observations.

use std::path::Path;

use burn::tensor::{Device, Tensor};
use critic_envs::{Action, Env, ObsNormalizer, Space};
use rand::Rng;
use rand::SeedableRng;

use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::eval::{EvalSettings, EvalStats, evaluate};
use crate::nn::{Actor, Critic, NetworkShape, PolicyNetwork, ValueNetwork};
use crate::run::checkpoint::{self, ACTOR_FILE, CONFIG_FILE, CRITIC_FILE, NORMALIZER_FILE, Spaces};
use crate::tensor::rows_to_tensor;

/// How [`TrainedPolicy::act`] chooses an action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActMode {
    /// The Gaussian mean, or the most likely discrete action.
    Deterministic,
    /// A sample from the policy's distribution.
    Sampled,
}

/// Actor, critic and frozen normaliser of a finished (or checkpointed) run: critic's own
/// networks ([`TrainedPolicy::load`]) or yours ([`TrainedPolicy::load_with`]).
pub struct TrainedPolicy<P = Actor, V = Critic> {
    actor: P,
    critic: V,
    pub(crate) normalizer: Option<ObsNormalizer>,
    spaces: Spaces,
    obs_dim: usize,
    pub(crate) device: Device,
    /// The checkpoint folder it was loaded from.
    checkpoint: std::path::PathBuf,
}

impl TrainedPolicy {
    /// Loads the policy of the latest complete checkpoint of the run folder `dir` (or of the
    /// checkpoint folder `dir`), onto `device` (a plain device), with critic's own networks
    /// as the run's `config.toml` describes them.
    pub fn load(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        Self::load_networks(dir, device, true, |config, shape| {
            // Weights are overwritten by the file; the init only builds the architecture.
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
            let actor = (config.actor).init(shape.obs_dim, &shape.action_space, &mut rng, device);
            let critic = config.critic.init(shape.obs_dim, &mut rng, device);
            (actor, critic)
        })
    }
}

impl<P: PolicyNetwork, V: ValueNetwork> TrainedPolicy<P, V> {
    /// Loads the policy of a run trained with networks of your own
    /// ([`crate::TrainerBuilder::networks`]): `make` builds them as the run did (the same
    /// architecture; their weights are then read from the checkpoint), on `shape.device`
    /// (`device` here).
    pub fn load_with(
        dir: &Path,
        device: &Device,
        make: impl FnOnce(&NetworkShape) -> (P, V),
    ) -> Result<Self, TrainError> {
        Self::load_networks(dir, device, false, |_, shape| make(shape))
    }

    /// The policy of `dir` with the networks `make` builds; `builtin`: they are critic's MLPs
    /// of the config's `[actor]` and `[critic]`.
    fn load_networks(
        dir: &Path,
        device: &Device,
        builtin: bool,
        make: impl FnOnce(&TrainConfig, &NetworkShape) -> (P, V),
    ) -> Result<Self, TrainError> {
        let dir = &checkpoint::resolve(dir)?;
        crate::run::checksums::verify(dir)?;
        let config = TrainConfig::load_complete(&dir.join(CONFIG_FILE))?;
        if let (true, crate::config::Networks::Custom(name)) = (builtin, &config.networks) {
            return Err(TrainError::Mismatch(format!(
                "{} was trained with networks of a program's own (`{name}`), not critic's MLPs; \
                 load it with TrainedPolicy::load_with and the same networks",
                dir.display()
            )));
        }
        let spaces = checkpoint::load_spaces(dir)?;
        let obs_dim = spaces.observation.flat_dim();
        let shape = NetworkShape {
            obs_dim,
            observation_space: spaces.observation.clone(),
            action_space: spaces.action.clone(),
            device: device.clone(),
        };
        let (actor, critic) = make(&config, &shape);
        let actor = checkpoint::load_module(actor, &dir.join(ACTOR_FILE))?;
        let critic = checkpoint::load_module(critic, &dir.join(CRITIC_FILE))?;
        let normalizer = if config.normalize_observations {
            let mut n = ObsNormalizer::load(&dir.join(NORMALIZER_FILE))?;
            if n.stats.dim() != obs_dim {
                return Err(TrainError::Mismatch(format!(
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
            spaces,
            obs_dim,
            device: device.clone(),
            checkpoint: dir.clone(),
        })
    }

    /// The policy network.
    pub fn actor(&self) -> &P {
        &self.actor
    }

    /// The value network.
    pub fn critic(&self) -> &V {
        &self.critic
    }

    /// The action space the policy acts in.
    pub fn action_space(&self) -> &Space {
        &self.spaces.action
    }

    /// The observation space the policy was trained on.
    pub fn observation_space(&self) -> &Space {
        &self.spaces.observation
    }

    /// The checkpoint folder the policy was loaded from.
    pub fn checkpoint_dir(&self) -> &Path {
        &self.checkpoint
    }

    /// An error unless `env` has the spaces the policy was trained on.
    pub fn check_env(&self, env: &dyn Env) -> Result<(), TrainError> {
        for (what, found, expected) in [
            (
                "observation",
                env.observation_space(),
                &self.spaces.observation,
            ),
            ("action", env.action_space(), &self.spaces.action),
        ] {
            if found != expected {
                return Err(TrainError::Mismatch(format!(
                    "env `{}` has {what} space {}, but the policy was trained on {}; evaluate \
                     it on the env it was trained on",
                    env.id(),
                    found.describe(),
                    expected.describe()
                )));
            }
        }
        Ok(())
    }

    fn input(&self, obs: &[f64]) -> Result<Tensor<2>, TrainError> {
        if obs.len() != self.obs_dim {
            return Err(TrainError::Mismatch(format!(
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
        self.spaces
            .action
            .clip_action(&action)
            .map_err(TrainError::Mismatch)
    }

    /// The critic's value of one raw observation.
    pub fn value(&self, obs: &[f64]) -> Result<f64, TrainError> {
        Ok(self.critic.forward(self.input(obs)?).into_scalar::<f32>() as f64)
    }

    /// Runs deterministic episodes of `env` as the trainer's evaluation does (see
    /// [`EvalSettings`]), after checking that `env` has the policy's spaces.
    pub fn evaluate(
        &self,
        env: &mut dyn Env,
        settings: EvalSettings,
    ) -> Result<EvalStats, TrainError> {
        self.check_env(env)?;
        evaluate(
            env,
            &self.actor,
            &self.critic,
            self.normalizer.as_ref(),
            &self.device,
            settings,
        )
    }
}
