//! The rollout buffer, time-major `[steps, envs]`, and generalised advantage estimation.
//!
//! Index `t * envs + e` holds step `t` of env `e`. For each step the buffer keeps the
//! (normalised) observation acted on, the raw action sampled (before clipping to the bounds),
//! the critic's value of that observation, the raw reward, the `terminated` and `truncated`
//! flags, and for a truncated step the critic's value of the episode's true final observation.
//!
//! GAE (Schulman et al. 2016), with `s'_t` the true next observation:
//! `delta_t = r_t + gamma * V(s'_t) * (1 - terminated_t) - V(s_t)` and
//! `A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}`, `done_t = terminated_t or truncated_t`.
//! `V(s'_t)` is the next step's value within an episode, the final observation's value after a
//! truncation, 0 after a termination (terminated wins when both flags are set), and the value
//! of the observation after the last step at the end of the rollout. Value targets are
//! `R_t = A_t + V(s_t)`. With lambda = 1 the advantages are Monte-Carlo returns (bootstrapped
//! at cuts) minus the values; with lambda = 0 they are one-step TD errors.

/// One rollout of `steps` steps from each of `envs` envs.
#[derive(Clone, Debug)]
pub struct RolloutBuffer {
    steps: usize,
    envs: usize,
    obs_dim: usize,
    act_dim: usize,
    /// Observations, `[steps * envs, obs_dim]`.
    pub obs: Vec<f32>,
    /// Raw sampled actions, `[steps * envs, act_dim]` (a discrete index is stored as a float).
    pub actions: Vec<f32>,
    /// Critic values of `obs`, `[steps * envs]`.
    pub values: Vec<f64>,
    /// Raw rewards, `[steps * envs]`.
    pub rewards: Vec<f64>,
    /// Whether the step ended its episode in a terminal state.
    pub terminated: Vec<bool>,
    /// Whether the step cut its episode short.
    pub truncated: Vec<bool>,
    /// Value of the true final observation for truncated steps (0 elsewhere).
    pub final_values: Vec<f64>,
}

/// Advantages and value targets of a rollout, `[steps * envs]`, time-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Advantages {
    /// GAE advantages (not normalised).
    pub advantages: Vec<f64>,
    /// Value targets `advantages + values`.
    pub returns: Vec<f64>,
}

impl RolloutBuffer {
    /// An empty buffer for `steps` steps of `envs` envs.
    pub fn new(steps: usize, envs: usize, obs_dim: usize, act_dim: usize) -> Self {
        let n = steps * envs;
        Self {
            steps,
            envs,
            obs_dim,
            act_dim,
            obs: Vec::with_capacity(n * obs_dim),
            actions: Vec::with_capacity(n * act_dim),
            values: Vec::with_capacity(n),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            final_values: Vec::with_capacity(n),
        }
    }

    /// Steps per env.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Number of envs.
    pub fn envs(&self) -> usize {
        self.envs
    }

    /// Elements of one observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Elements of one action.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Transitions stored so far.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Whether all `steps * envs` transitions are stored.
    pub fn is_full(&self) -> bool {
        self.len() == self.steps * self.envs
    }

    /// Empties the buffer, keeping its memory.
    pub fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.values.clear();
        self.rewards.clear();
        self.terminated.clear();
        self.truncated.clear();
        self.final_values.clear();
    }

    /// Stores one step of every env. Slices are env-major: `obs` is `[envs, obs_dim]`.
    ///
    /// # Panics
    /// If the buffer is full or a slice has the wrong length: both are bugs in the caller.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        values: &[f64],
        rewards: &[f64],
        terminated: &[bool],
        truncated: &[bool],
        final_values: &[f64],
    ) {
        let n = self.envs;
        assert!(!self.is_full(), "rollout buffer is full");
        assert_eq!(obs.len(), n * self.obs_dim);
        assert_eq!(actions.len(), n * self.act_dim);
        for s in [
            values.len(),
            rewards.len(),
            terminated.len(),
            truncated.len(),
            final_values.len(),
        ] {
            assert_eq!(s, n);
        }
        self.obs.extend_from_slice(obs);
        self.actions.extend_from_slice(actions);
        self.values.extend_from_slice(values);
        self.rewards.extend_from_slice(rewards);
        self.terminated.extend_from_slice(terminated);
        self.truncated.extend_from_slice(truncated);
        self.final_values.extend_from_slice(final_values);
    }

    /// Sets the critic's values of a full buffer's observations and, for truncated steps, of
    /// their final observations (0 elsewhere), both `[steps * envs]`: the trainer stores the
    /// steps with values 0 and computes all values in one forward after the rollout.
    ///
    /// # Panics
    /// If the buffer is not full or a slice has the wrong length.
    pub fn set_values(&mut self, values: &[f64], final_values: &[f64]) {
        assert!(self.is_full(), "values are set on a full rollout");
        assert_eq!(values.len(), self.len());
        assert_eq!(final_values.len(), self.len());
        self.values.copy_from_slice(values);
        self.final_values.copy_from_slice(final_values);
    }

    /// GAE advantages and value targets, given the values of the observations that follow
    /// the last step (`[envs]`).
    ///
    /// # Panics
    /// If the buffer is not full or `last_values` has the wrong length.
    pub fn advantages(&self, last_values: &[f64], gamma: f64, gae_lambda: f64) -> Advantages {
        assert!(self.is_full(), "GAE needs a full rollout");
        assert_eq!(last_values.len(), self.envs);
        let (t_max, n) = (self.steps, self.envs);
        let mut advantages = vec![0.0; t_max * n];
        for (e, &last_value) in last_values.iter().enumerate() {
            let mut next_advantage = 0.0;
            for t in (0..t_max).rev() {
                let i = t * n + e;
                let done = self.terminated[i] || self.truncated[i];
                let next_value = if self.terminated[i] {
                    0.0
                } else if self.truncated[i] {
                    self.final_values[i]
                } else if t + 1 < t_max {
                    self.values[i + n]
                } else {
                    last_value
                };
                let delta = self.rewards[i] + gamma * next_value - self.values[i];
                let carry = if done {
                    0.0
                } else {
                    gamma * gae_lambda * next_advantage
                };
                advantages[i] = delta + carry;
                next_advantage = advantages[i];
            }
        }
        let returns = advantages
            .iter()
            .zip(&self.values)
            .map(|(a, v)| a + v)
            .collect();
        Advantages {
            advantages,
            returns,
        }
    }
}

/// Explained variance `1 - Var(y - y_hat) / Var(y)`: 1 is perfect, 0 no better than a constant,
/// negative worse. `None` when `y` is constant (a batch of one, say): it is not defined.
pub fn explained_variance(y_hat: &[f64], y: &[f64]) -> Option<f64> {
    let var = |x: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = x.collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / v.len() as f64
    };
    let var_y = var(&mut y.iter().copied());
    if !(var_y > 0.0 && var_y.is_finite()) {
        return None;
    }
    Some(1.0 - var(&mut y.iter().zip(y_hat).map(|(a, b)| a - b)) / var_y)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    /// A buffer of one env with the given rewards, values and flags.
    fn single_env(
        rewards: &[f64],
        values: &[f64],
        term: &[bool],
        trunc: &[bool],
        finals: &[f64],
    ) -> RolloutBuffer {
        let mut b = RolloutBuffer::new(rewards.len(), 1, 1, 1);
        for t in 0..rewards.len() {
            b.push(
                &[0.0],
                &[0.0],
                &[values[t]],
                &[rewards[t]],
                &[term[t]],
                &[trunc[t]],
                &[finals[t]],
            );
        }
        b
    }

    #[test]
    fn lambda_one_gives_discounted_returns_minus_values() {
        let r = [1.0, 2.0, 3.0, 4.0];
        let v = [0.5, -1.0, 2.0, 0.25];
        let b = single_env(&r, &v, &[false; 4], &[false; 4], &[0.0; 4]);
        let g: f64 = 0.9;
        let last = 10.0;
        let adv = b.advantages(&[last], g, 1.0);
        for t in 0..4 {
            let ret: f64 = (t..4).map(|k| g.powi((k - t) as i32) * r[k]).sum::<f64>()
                + g.powi((4 - t) as i32) * last;
            assert!((adv.advantages[t] - (ret - v[t])).abs() < 1e-12, "t={t}");
            assert!((adv.returns[t] - ret).abs() < 1e-12);
        }
    }

    #[test]
    fn lambda_zero_gives_td_errors_and_termination_cuts_the_bootstrap() {
        let r = [1.0, 1.0, 1.0];
        let v = [0.3, 0.6, 0.9];
        let b = single_env(&r, &v, &[false, true, false], &[false; 3], &[0.0; 3]);
        let adv = b.advantages(&[2.0], 0.99, 0.0);
        let want = [1.0 + 0.99 * 0.6 - 0.3, 1.0 - 0.6, 1.0 + 0.99 * 2.0 - 0.9];
        for t in 0..3 {
            assert!((adv.advantages[t] - want[t]).abs() < 1e-12, "t={t}");
        }
    }

    #[test]
    fn truncation_bootstraps_from_the_final_observation_and_stops_the_trace() {
        let (g, l) = (0.99, 0.95);
        let r = [1.0, 1.0, 1.0];
        let v = [5.0, 6.0, 7.0];
        // Step 1 is truncated: its bootstrap is V(final obs) = 8, not V(s_2) = 7.
        let b = single_env(
            &r,
            &v,
            &[false, false, false],
            &[false, true, false],
            &[0.0, 8.0, 0.0],
        );
        let adv = b.advantages(&[3.0], g, l);
        let d2 = 1.0 + g * 3.0 - 7.0;
        let d1 = 1.0 + g * 8.0 - 6.0;
        let d0 = 1.0 + g * 6.0 - 5.0;
        let want = [d0 + g * l * d1, d1, d2];
        for t in 0..3 {
            assert!(
                (adv.advantages[t] - want[t]).abs() < 1e-12,
                "t={t}: {} vs {}",
                adv.advantages[t],
                want[t]
            );
        }
    }

    #[test]
    fn terminated_wins_when_both_flags_are_set() {
        let b = single_env(&[1.0], &[0.5], &[true], &[true], &[100.0]);
        let adv = b.advantages(&[100.0], 0.99, 0.95);
        assert!((adv.advantages[0] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn envs_are_independent_in_time_major_storage() {
        // Two envs: env 0 always rewards 1, env 1 always 0; values 0.
        let mut b = RolloutBuffer::new(3, 2, 1, 1);
        for _ in 0..3 {
            b.push(
                &[0.0, 0.0],
                &[0.0, 0.0],
                &[0.0, 0.0],
                &[1.0, 0.0],
                &[false; 2],
                &[false; 2],
                &[0.0; 2],
            );
        }
        let adv = b.advantages(&[0.0, 0.0], 0.5, 1.0);
        assert_eq!(adv.advantages, vec![1.75, 0.0, 1.5, 0.0, 1.0, 0.0]);
    }

    #[test]
    fn explained_variance_is_one_for_perfect_and_zero_for_the_mean() {
        let y = [1.0, 2.0, 3.0];
        assert!((explained_variance(&y, &y).unwrap() - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[2.0, 2.0, 2.0], &y).unwrap().abs() < 1e-12);
        assert_eq!(explained_variance(&[2.0], &[5.0]), None);
    }
}
