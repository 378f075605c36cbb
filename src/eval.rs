//! Deterministic evaluation and the paper's value-estimation error.

use burn::tensor::Device;
use critic_envs::{Env, ObsNormalizer};

use crate::nn::{Actor, Critic};
use crate::tensor::rows_to_tensor;
use crate::trainer::TrainError;

/// Results of evaluation episodes run with the deterministic policy (the mean action).
#[derive(Clone, Debug, PartialEq)]
pub struct EvalStats {
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Mean episode length.
    pub mean_length: f64,
    /// Mean value-estimation error at the start state, `eta(s0) = sum_t gamma^t r_t - V(s0)`.
    pub value_error: f64,
}

/// Runs `episodes` episodes of `env` with the deterministic policy, episode `k` reset with
/// `seed + k`, observations normalised by the (frozen) `normalizer`.
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    env: &mut dyn Env,
    actor: &Actor,
    critic: &Critic,
    normalizer: Option<&ObsNormalizer>,
    device: &Device,
    episodes: usize,
    seed: u64,
    gamma: f64,
) -> Result<EvalStats, TrainError> {
    let (mut ret_sum, mut len_sum, mut err_sum) = (0.0, 0.0, 0.0);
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
            let action = actor.forward(obs).mode().remove(0);
            let step = env.step(&action)?;
            critic_envs::check_step(env, 0, len as u64 + 1, &step)?;
            ret += step.reward;
            disc += discount * step.reward;
            discount *= gamma;
            len += 1;
            if step.done() {
                break;
            }
            obs = to_tensor(step.obs);
        }
        ret_sum += ret;
        len_sum += len as f64;
        err_sum += disc - v0;
    }
    let n = episodes.max(1) as f64;
    Ok(EvalStats {
        mean_return: ret_sum / n,
        mean_length: len_sum / n,
        value_error: err_sum / n,
    })
}
