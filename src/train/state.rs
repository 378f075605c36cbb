//! The trainer's state in a checkpoint: [`Trainer::save_checkpoint`] writes every piece of it,
//! [`Trainer::restore`] checks all of it before it changes anything (see
//! [`crate::run::checkpoint`] for the files).

use std::path::Path;

use burn::optim::OptimizerRecord;
use critic_envs::{ObsNormalizer, VecEnvState};
use serde::{Deserialize, Serialize};

use super::reward_norm::RewardNormalizer;
use crate::algo::PolicyUpdate;
use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::nn::{PolicyNetwork, ValueNetwork};
use crate::run::checkpoint::{self as ckpt, RngState, Spaces};

use super::{RECENT_EPISODES, Trainer};

impl<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync> Trainer<P, V, U> {
    /// The spaces the networks were built for.
    pub fn spaces(&self) -> Spaces {
        Spaces {
            observation: self.envs.observation_space().clone(),
            action: self.envs.action_space().clone(),
        }
    }

    /// Writes a complete checkpoint (see [`crate::run::checkpoint`] for its files) into `dir`,
    /// which must not exist yet or be empty; every file is fsynced. For crash-safe checkpoints
    /// inside a run folder, [`crate::run()`] writes them this way and then switches the
    /// folder's `latest` to them atomically.
    ///
    /// Refuses to write non-finite parameters or statistics.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<(), TrainError> {
        if let Some(n) = self.pending_rollout {
            return Err(TrainError::CallOrder(format!(
                "cannot save a checkpoint between Trainer::collect and Trainer::update: \
                 rollout {n} was collected and not trained on yet; save after update(&rollout) \
                 (or before collect)"
            )));
        }
        std::fs::create_dir_all(dir).map_err(|e| TrainError::io("create", dir, e))?;
        ckpt::write_new(
            &dir.join(ckpt::CONFIG_FILE),
            self.config.to_toml().as_bytes(),
        )?;
        ckpt::save_spaces(dir, &self.spaces())?;
        ckpt::save_module(&self.agent.actor, "actor", &dir.join(ckpt::ACTOR_FILE))?;
        ckpt::save_module(&self.agent.critic, "critic", &dir.join(ckpt::CRITIC_FILE))?;
        let (actor_adam, critic_adam) = self.agent.optimizer_records();
        for (record, file) in [
            (actor_adam, ckpt::ACTOR_ADAM_FILE),
            (critic_adam, ckpt::CRITIC_ADAM_FILE),
        ] {
            ckpt::save_optimizer(record, &dir.join(file))?;
        }
        self.normalizer.save(&dir.join(ckpt::NORMALIZER_FILE))?;
        let state = TrainerState {
            format: TrainerState::FORMAT,
            iteration: self.iteration,
            env_steps: self.env_steps,
            obs: self.obs.clone(),
            recent_returns: self.recent_returns.iter().copied().collect(),
            action_rng: RngState::of(&self.action_rng),
            update_rng: RngState::of(&self.update_rng),
            last_losses: self.last_losses.clone(),
            reward_normalizer: self.reward_normalizer.clone(),
        };
        let reward_state_finite = state.reward_normalizer.as_ref().is_none_or(|n| {
            n.returns
                .iter()
                .chain(&n.stats.mean)
                .chain(&n.stats.var)
                .all(|x| x.is_finite())
        });
        if !reward_state_finite {
            return Err(TrainError::NonFiniteState(
                "the reward normaliser's returns or statistics are not finite; not writing a \
                 checkpoint"
                    .into(),
            ));
        }
        if state.obs.iter().any(|x| !x.is_finite()) {
            return Err(TrainError::NonFiniteState(
                "the current observations are not finite; not writing a checkpoint".into(),
            ));
        }
        ckpt::write_json(&dir.join(ckpt::TRAINER_FILE), &state)?;
        // With a rollout collected ahead (overlap), the envs as they were before it: the state
        // the rest of the checkpoint is at.
        let envs = match &self.ahead {
            Some(ahead) => ahead.envs_before.clone(),
            None => self.envs.save_state()?,
        };
        ckpt::write_json(&dir.join(ckpt::ENVS_FILE), &envs)?;
        // Last: a folder with checksums is complete.
        crate::run::checksums::seal(dir)
    }

    /// Restores the whole state of the checkpoint in `dir` (written by
    /// [`Trainer::save_checkpoint`] of a trainer with the same config, but for `total_steps`,
    /// on the same kind of envs), so that training continues exactly as the run that saved
    /// it would have.
    ///
    /// Envs that could not save their state (see [`critic_envs::Env::save_state`]) start fresh
    /// episodes instead; the report lists them.
    pub fn restore(&mut self, dir: &Path) -> Result<RestoreReport, TrainError> {
        crate::run::checksums::verify(dir)?;
        let mut saved = TrainConfig::load_complete(&dir.join(ckpt::CONFIG_FILE))?;
        // The same task through another implementation (`Hopper` saved, `gym:Hopper` now) is
        // the same config; whether the env states fit is for the envs to say.
        if critic_envs::task_id(&saved.env) == critic_envs::task_id(&self.config.env) {
            saved.env = self.config.env.clone();
        }
        if let Some(key) =
            crate::config::first_difference(&saved, &self.config, &resume_may_change())
        {
            return Err(TrainError::ConfigChanged {
                path: dir.to_path_buf(),
                message: format!(
                    "the checkpoint {} was saved with another config: `{key}` differs",
                    dir.display()
                ),
                key,
            });
        }
        let spaces = ckpt::load_spaces(dir)?;
        if spaces != self.spaces() {
            return Err(TrainError::Mismatch(format!(
                "the checkpoint {} was saved for observation space {} and action space {}, \
                 but the envs have {} and {}",
                dir.display(),
                spaces.observation.describe(),
                spaces.action.describe(),
                self.envs.observation_space().describe(),
                self.envs.action_space().describe()
            )));
        }
        let state: TrainerState = ckpt::read_json(&dir.join(ckpt::TRAINER_FILE))?;
        if state.format != TrainerState::FORMAT {
            return Err(TrainError::corrupt(
                &dir.join(ckpt::TRAINER_FILE),
                format!(
                    "{} has checkpoint format {}; this critic reads format {}",
                    dir.join(ckpt::TRAINER_FILE).display(),
                    state.format,
                    TrainerState::FORMAT
                ),
            ));
        }
        let batch = self.config.batch_size() as u64;
        let named = ckpt::iteration_of(dir).filter(|_| ckpt::is_checkpoint_name(dir));
        if named.is_some_and(|n| n != state.iteration)
            || state.iteration.checked_mul(batch) != Some(state.env_steps)
        {
            return Err(TrainError::corrupt(
                &dir.join(ckpt::TRAINER_FILE),
                format!(
                    "{} does not agree with its checkpoint: iteration {} and env_steps {} (a batch \
                 is {batch} env steps){}; the file was changed by hand",
                    dir.join(ckpt::TRAINER_FILE).display(),
                    state.iteration,
                    state.env_steps,
                    named.map_or(String::new(), |n| format!(
                        ", in the folder of iteration {n}"
                    ))
                ),
            ));
        }
        let n = self.envs.num_envs() * self.envs.obs_dim();
        if state.obs.len() != n || state.recent_returns.len() > RECENT_EPISODES {
            return Err(TrainError::Mismatch(format!(
                "{} does not fit this run ({} observation values, expected {n})",
                dir.join(ckpt::TRAINER_FILE).display(),
                state.obs.len()
            )));
        }
        let reward_state_fits = match &state.reward_normalizer {
            None => !self.config.normalize_rewards,
            Some(n) => {
                self.config.normalize_rewards
                    && n.returns.len() == self.envs.num_envs()
                    && n.stats.dim() == 1
            }
        };
        if !reward_state_fits {
            return Err(TrainError::Mismatch(format!(
                "{} does not fit this run: its reward normaliser state is {} but \
                 normalize_rewards is {} for {} envs",
                dir.join(ckpt::TRAINER_FILE).display(),
                match &state.reward_normalizer {
                    None => "missing".to_string(),
                    Some(n) => format!("for {} envs", n.returns.len()),
                },
                self.config.normalize_rewards,
                self.envs.num_envs()
            )));
        }
        let bad_rng = |e: String| {
            TrainError::corrupt(
                &dir.join(ckpt::TRAINER_FILE),
                format!("{}: {e}", dir.join(ckpt::TRAINER_FILE).display()),
            )
        };
        let action_rng = state.action_rng.restore().map_err(bad_rng)?;
        let update_rng = state.update_rng.restore().map_err(bad_rng)?;
        let normalizer = ObsNormalizer::load(&dir.join(ckpt::NORMALIZER_FILE))?;
        if normalizer.stats.dim() != self.envs.obs_dim() {
            return Err(TrainError::Mismatch(format!(
                "{} has statistics for {} values, the envs observe {}",
                dir.join(ckpt::NORMALIZER_FILE).display(),
                normalizer.stats.dim(),
                self.envs.obs_dim()
            )));
        }
        let actor = ckpt::load_module(self.agent.actor.clone(), &dir.join(ckpt::ACTOR_FILE))?;
        let critic = ckpt::load_module(self.agent.critic.clone(), &dir.join(ckpt::CRITIC_FILE))?;
        let load_adam = |file: &str| {
            let path = dir.join(file);
            if !path.is_file() {
                return Err(TrainError::corrupt(
                    &path,
                    format!("checkpoint file {} does not exist", path.display()),
                ));
            }
            OptimizerRecord::load(&path).map_err(|e| {
                TrainError::corrupt(
                    &path,
                    format!(
                        "{} is not a valid optimizer state (truncated or corrupt): {e:?}",
                        path.display()
                    ),
                )
            })
        };
        let (actor_adam, critic_adam) = (
            load_adam(ckpt::ACTOR_ADAM_FILE)?,
            load_adam(ckpt::CRITIC_ADAM_FILE)?,
        );
        let envs: VecEnvState = ckpt::read_json(&dir.join(ckpt::ENVS_FILE))?;

        // Everything is read and checked: now change the trainer.
        self.ahead = None;
        self.pending_rollout = None;
        let fresh_seed = self
            .config
            .seed
            .wrapping_add(FRESH_SEED_OFFSET)
            .wrapping_add(state.iteration.wrapping_mul(self.envs.num_envs() as u64));
        let fresh = self.envs.load_state(&envs, fresh_seed)?;
        self.agent.actor = actor;
        self.agent.critic = critic;
        self.agent.load_optimizer_records(actor_adam, critic_adam);
        self.normalizer = normalizer;
        self.obs = state.obs;
        let dim = self.envs.obs_dim();
        let mut fresh_envs = Vec::with_capacity(fresh.len());
        for (i, mut first) in fresh {
            if self.config.normalize_observations {
                self.normalizer.normalize(&mut first);
            }
            self.obs[i * dim..(i + 1) * dim].copy_from_slice(&first);
            fresh_envs.push(i);
        }
        self.action_rng = action_rng;
        self.update_rng = update_rng;
        self.iteration = state.iteration;
        self.env_steps = state.env_steps;
        self.recent_returns = state.recent_returns.into_iter().collect();
        self.last_losses = state.last_losses;
        self.reward_normalizer = state.reward_normalizer;
        Ok(RestoreReport {
            iteration: self.iteration,
            env_steps: self.env_steps,
            fresh_envs,
        })
    }
}

/// The config keys a resume may change: `total_steps` (to extend the run) and the keys that
/// only change the speed ([`crate::config::SPEED_KEYS`]).
pub(crate) fn resume_may_change() -> Vec<&'static str> {
    let mut keys = vec!["total_steps"];
    keys.extend(crate::config::SPEED_KEYS);
    keys
}

/// Seeds of envs that start fresh episodes on a resume are derived from the run seed plus this.
const FRESH_SEED_OFFSET: u64 = 7_000_003;

/// What [`Trainer::restore`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RestoreReport {
    /// Iterations done at the checkpoint.
    pub iteration: u64,
    /// Env steps taken at the checkpoint.
    pub env_steps: u64,
    /// Envs whose state could not be restored: they started fresh episodes.
    pub fresh_envs: Vec<usize>,
}

/// The losses of one iteration, kept for the message of a later non-finite update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct LastLosses {
    pub(super) iteration: u64,
    pub(super) value_loss_before: f64,
    pub(super) value_loss_after: f64,
    pub(super) policy_loss: f64,
}

/// `trainer.json`: the trainer's own state in a checkpoint.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainerState {
    format: u32,
    iteration: u64,
    env_steps: u64,
    /// The normalised observations the next step acts on, `[num_envs, obs_dim]`.
    obs: Vec<f64>,
    recent_returns: Vec<f64>,
    action_rng: RngState,
    update_rng: RngState,
    last_losses: Option<LastLosses>,
    /// Reward normalisation's returns and statistics (`normalize_rewards`; absent without).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    reward_normalizer: Option<RewardNormalizer>,
}

impl TrainerState {
    const FORMAT: u32 = 1;
}
