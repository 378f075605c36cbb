//! Deterministic evaluation and the paper's value-estimation error.

use burn::tensor::Device;
use critic_envs::{Env, ObsNormalizer};

use crate::error::TrainError;
use crate::nn::{PolicyNetwork, ValueNetwork};
use crate::tensor::rows_to_tensor;

/// Results of evaluation episodes run with the deterministic policy (the mean action).
#[derive(Clone, Debug, PartialEq)]
pub struct EvalStats {
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Standard deviation of the returns over the episodes.
    pub std_return: f64,
    /// Mean episode length.
    pub mean_length: f64,
    /// Mean value-estimation error at the start state, `eta(s0) = sum_t gamma^t r_t - V(s0)`.
    pub value_error: f64,
}

/// How to evaluate: episode `k` is reset with `seed + k`; an episode is cut after
/// `max_steps` steps (counted as ended there), so a policy that never ends one cannot hang.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalSettings {
    /// Episodes to run.
    pub episodes: usize,
    /// Seed of the first episode's reset.
    pub seed: u64,
    /// Discount of the value-estimation error.
    pub gamma: f64,
    /// The most steps of one episode.
    pub max_steps: usize,
}

/// Runs episodes of `env` with the deterministic policy, observations normalised by the
/// (frozen) `normalizer`.
pub fn evaluate<P: PolicyNetwork, V: ValueNetwork>(
    env: &mut dyn Env,
    actor: &P,
    critic: &V,
    normalizer: Option<&ObsNormalizer>,
    device: &Device,
    settings: EvalSettings,
) -> Result<EvalStats, TrainError> {
    let EvalSettings {
        episodes,
        seed,
        gamma,
        max_steps,
    } = settings;
    let (mut returns, mut len_sum, mut err_sum) = (Vec::with_capacity(episodes), 0.0, 0.0);
    let to_tensor = |mut obs: Vec<f64>| {
        if let Some(n) = normalizer {
            n.normalize(&mut obs);
        }
        rows_to_tensor(&obs, obs.len(), device)
    };
    for k in 0..episodes {
        let first = env.reset(Some(seed.wrapping_add(k as u64)))?.obs;
        critic_envs::check_observation(env, 0, 0, &first)?;
        let mut obs = to_tensor(first);
        let v0 = critic.forward(obs.clone()).into_scalar::<f32>() as f64;
        let (mut ret, mut disc, mut discount, mut len) = (0.0, 0.0, 1.0, 0usize);
        loop {
            // The env sees the mean clipped to its bounds, as in training.
            let mean = actor.forward(obs).mode().remove(0);
            let action = env.action_space().clip_action(&mean).map_err(|reason| {
                critic_envs::EnvError::InvalidAction {
                    env: env.id().to_string(),
                    reason,
                }
            })?;
            let step = env.step(&action)?;
            critic_envs::check_step(env, 0, len as u64 + 1, &step)?;
            ret += step.reward;
            disc += discount * step.reward;
            discount *= gamma;
            len += 1;
            if step.done() || len >= max_steps {
                break;
            }
            obs = to_tensor(step.obs);
        }
        returns.push(ret);
        len_sum += len as f64;
        err_sum += disc - v0;
    }
    let n = episodes.max(1) as f64;
    let mean_return = returns.iter().sum::<f64>() / n;
    let std_return = (returns
        .iter()
        .map(|r| (r - mean_return).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    Ok(EvalStats {
        mean_return,
        std_return,
        mean_length: len_sum / n,
        value_error: err_sum / n,
    })
}
