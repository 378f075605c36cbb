//! Collecting a rollout: `num_steps` steps of every env with the current stochastic policy,
//! into the buffer, with what the steps change besides (observation and reward normalisers,
//! the action RNG, finished episodes) kept aside until the iteration takes it over.

use burn::tensor::Device;
use critic_envs::{EpisodeStats, ObsNormalizer, VecEnv, VecEnvState};
use rand_chacha::ChaCha8Rng;

use super::buffer::RolloutBuffer;
use super::reward_norm::RewardNormalizer;
use crate::algo::PolicyUpdate;
use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::nn::{PolicyNetwork, ValueNetwork};
use crate::tensor::{rows_to_tensor, to_f32s};

use super::{RECENT_EPISODES, Trainer};

/// What a rollout changes besides the envs and the buffer it fills: the trainer takes it over
/// when the iteration that uses the rollout starts, so that a rollout collected ahead
/// (`overlap`) leaves the trainer as it was until then.
pub(super) struct Collected {
    /// Normalised observations after the last step, `[num_envs, obs_dim]`.
    pub(super) obs: Vec<f64>,
    /// The normaliser, updated with every observation of the rollout.
    pub(super) normalizer: ObsNormalizer,
    pub(super) action_rng: ChaCha8Rng,
    /// The reward normaliser, updated with every step of the rollout (`normalize_rewards`).
    pub(super) reward_normalizer: Option<RewardNormalizer>,
    /// The episodes that ended, in the order they ended.
    pub(super) episodes: Vec<EpisodeStats>,
    /// Buffer indices of the steps that truncated their episode (and did not terminate it).
    pub(super) truncated: Vec<usize>,
    /// The normalised final observations of those steps, `[truncated.len(), obs_dim]`.
    pub(super) final_obs: Vec<f64>,
}

/// A rollout collected during the previous iteration's critic steps (`overlap`).
pub(super) struct Ahead {
    /// The rollout, or the error that stopped it, which the next iteration returns.
    pub(super) collected: Result<Collected, TrainError>,
    /// Seconds it took.
    pub(super) seconds: f64,
    /// The envs' state before it: what a checkpoint saves ([`Trainer::save_checkpoint`]), and
    /// what a stop puts back ([`Trainer::pause`]).
    pub(super) envs_before: VecEnvState,
}

/// What a rollout starts from: observations, observation normaliser, action RNG, reward
/// normaliser.
pub(super) type RolloutOrigin = (
    Vec<f64>,
    ObsNormalizer,
    ChaCha8Rng,
    Option<RewardNormalizer>,
);

/// Fills `buffer` with `config.num_steps` steps of `envs`, acting with `actor` (on the plain
/// device), from the observations, normaliser and action RNG in `from`; the values are left at
/// 0 for [`Trainer::values`].
pub(super) fn collect<P: PolicyNetwork>(
    envs: &mut VecEnv,
    buffer: &mut RolloutBuffer,
    actor: &P,
    config: &TrainConfig,
    device: &Device,
    from: RolloutOrigin,
) -> Result<Collected, TrainError> {
    let (mut obs, mut normalizer, mut action_rng, mut reward_normalizer) = from;
    let (n, obs_dim) = (envs.num_envs(), envs.obs_dim());
    let zeros = vec![0.0; n];
    let (mut episodes, mut truncated, mut final_obs) = (Vec::new(), Vec::new(), Vec::new());
    buffer.clear();
    for t in 0..config.num_steps {
        let obs_t = rows_to_tensor(&obs, obs_dim, device);
        let (raw, actions) = actor.forward(obs_t.clone()).sample(&mut action_rng);
        let step = envs.step(&actions)?;
        for i in 0..n {
            if step.truncated[i] && !step.terminated[i] {
                let mut last = step.final_obs[i]
                    .clone()
                    .expect("a truncated step has a final observation");
                if config.normalize_observations {
                    normalizer.normalize(&mut last);
                }
                truncated.push(t * n + i);
                final_obs.extend_from_slice(&last);
            }
        }
        episodes.extend(step.episodes.iter().flatten().copied());
        let scaled;
        let rewards = match &mut reward_normalizer {
            Some(n) => {
                scaled = n.normalize(&step.rewards, &step.terminated, config.gamma);
                &scaled
            }
            None => &step.rewards,
        };
        buffer.push(
            &to_f32s(obs_t),
            &raw,
            &zeros,
            rewards,
            &step.terminated,
            &step.truncated,
            &zeros,
        );
        obs = step.obs;
        if config.normalize_observations {
            normalizer.update_and_normalize(&mut obs);
        }
    }
    Ok(Collected {
        obs,
        normalizer,
        action_rng,
        reward_normalizer,
        episodes,
        truncated,
        final_obs,
    })
}

impl<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync> Trainer<P, V, U> {
    /// What the next rollout starts from: the current observations, the observation
    /// normaliser, the action RNG and the reward normaliser, as [`collect`] takes them.
    pub(super) fn rollout_origin(&self) -> RolloutOrigin {
        (
            self.obs.clone(),
            self.normalizer.clone(),
            self.action_rng.clone(),
            self.reward_normalizer.clone(),
        )
    }

    /// Takes over the state a rollout moved to.
    pub(super) fn take_over(&mut self, collected: &Collected) {
        self.obs.clone_from(&collected.obs);
        self.normalizer = collected.normalizer.clone();
        self.action_rng = collected.action_rng.clone();
        self.reward_normalizer
            .clone_from(&collected.reward_normalizer);
        self.env_steps += self.config.batch_size() as u64;
        for ep in &collected.episodes {
            if self.recent_returns.len() == RECENT_EPISODES {
                self.recent_returns.pop_front();
            }
            self.recent_returns.push_back(ep.episode_return);
        }
    }
}
