//! Reward normalisation (`normalize_rewards`), as Gymnasium's `NormalizeReward` wrapper
//! (`gymnasium.wrappers.vector.NormalizeReward`, the vector form of
//! `gymnasium/wrappers/stateful_reward.py`).
//!
//! Each env keeps a discounted return `G`; after each step of all envs
//! `G = G * gamma * (1 - terminated) + r` (a truncation does not reset it, as in Gymnasium),
//! one running mean and variance of `G` ([`RunningMeanStd`], shared by the envs like the
//! observation normaliser) is updated with the envs' `G`s, and each reward is divided by
//! `sqrt(var + 1e-8)` (not centred). Training uses the scaled rewards; the episode returns
//! that are logged are the raw ones.

use critic_envs::RunningMeanStd;
use serde::{Deserialize, Serialize};

/// Added to the variance before the square root.
pub const REWARD_EPSILON: f64 = 1e-8;

/// The state of reward normalisation: saved in a checkpoint (`trainer.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardNormalizer {
    /// Each env's discounted return `G`.
    pub returns: Vec<f64>,
    /// Running mean and variance of the `G`s (one element).
    pub stats: RunningMeanStd,
}

impl RewardNormalizer {
    /// Fresh state for `num_envs` envs: `G = 0`, and the statistics' start (mean 0, variance
    /// 1, count 1e-4).
    pub fn new(num_envs: usize) -> Self {
        Self {
            returns: vec![0.0; num_envs],
            stats: RunningMeanStd::new(1),
        }
    }

    /// Updates the returns and the statistics with one step of all envs (raw `rewards` and
    /// `terminated` flags, one per env), and returns the rewards scaled by the updated
    /// statistics.
    ///
    /// # Panics
    /// If the slices do not have one value per env.
    pub fn normalize(&mut self, rewards: &[f64], terminated: &[bool], gamma: f64) -> Vec<f64> {
        assert_eq!(rewards.len(), self.returns.len());
        assert_eq!(terminated.len(), self.returns.len());
        for ((g, &r), &term) in self.returns.iter_mut().zip(rewards).zip(terminated) {
            *g = *g * gamma * (1.0 - f64::from(u8::from(term))) + r;
        }
        self.stats.update(&self.returns);
        let scale = (self.stats.var[0] + REWARD_EPSILON).sqrt();
        rewards.iter().map(|r| r / scale).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rewards_are_scaled_by_the_std_of_the_discounted_returns_by_hand() {
        let mut n = RewardNormalizer::new(2);
        // Step 1: G = [1, 2]. Batch mean 1.5, population var 0.25, n = 2. From count 1e-4,
        // mean 0, var 1: total 2.0001, delta 1.5,
        // M2 = 1 * 1e-4 + 0.25 * 2 + 1.5^2 * 1e-4 * 2 / 2.0001 = 0.500324988750562,
        // var = M2 / 2.0001 = 0.250149986875937, mean = 1.5 * 2 / 2.0001 = 1.49992500374981.
        let r = n.normalize(&[1.0, 2.0], &[false, false], 0.5);
        assert_eq!(n.returns, vec![1.0, 2.0]);
        let var1 = 0.250_149_986_875_937;
        assert!((n.stats.var[0] - var1).abs() < 1e-12, "{}", n.stats.var[0]);
        assert!((n.stats.mean[0] - 1.499_925_003_749_81).abs() < 1e-12);
        let s1 = (var1 + 1e-8_f64).sqrt(); // 0.500149964...
        assert!(
            (r[0] - 1.0 / s1).abs() < 1e-9 && (r[1] - 2.0 / s1).abs() < 1e-9,
            "{r:?}"
        );
        assert!((r[0] - 1.999_400_282).abs() < 1e-6, "{r:?}");

        // Step 2: env 0 terminates, so its G restarts: G0 = 1 * 0.5 * 0 + 3 = 3; env 1 goes
        // on: G1 = 2 * 0.5 + 1 = 2.
        let r = n.normalize(&[3.0, 1.0], &[true, false], 0.5);
        assert_eq!(n.returns, vec![3.0, 2.0]);
        // Batch mean 2.5, var 0.25; count 2.0001 -> 4.0001, delta = 2.5 - 1.49992500374981;
        // M2 = var1 * 2.0001 + 0.25 * 2 + delta^2 * 2.0001 * 2 / 4.0001.
        let delta: f64 = 2.5 - 1.499_925_003_749_81;
        let m2 = var1 * 2.0001 + 0.5 + delta * delta * 2.0001 * 2.0 / 4.0001;
        let var2 = m2 / 4.0001; // 0.500112...
        assert!((n.stats.var[0] - var2).abs() < 1e-12);
        assert!((var2 - 0.500_112_495).abs() < 1e-6, "{var2}");
        let s2 = (var2 + 1e-8).sqrt();
        assert!((r[0] - 3.0 / s2).abs() < 1e-9 && (r[1] - 1.0 / s2).abs() < 1e-9);

        // A truncation (not a termination) keeps G: the caller passes only `terminated`.
        let r = n.normalize(&[0.0, 0.0], &[false, false], 0.5);
        assert_eq!(n.returns, vec![1.5, 1.0]);
        assert_eq!(r, vec![0.0, 0.0]);
    }
}
