//! The update step of each algorithm. Everything else (rollout, GAE, normalisation, logging)
//! is shared and lives in [`crate::trainer`].
//!
//! Both algorithms work on one [`Batch`] of transitions and on an [`Agent`] (actor, critic and
//! their Adam optimizers), and return [`UpdateStats`].

mod agent;
mod clip;
mod ppo;
mod vpg;

pub use agent::{Agent, Batch, NonFinite};
pub use clip::clip_grad_norm;
pub use ppo::Ppo;
pub use vpg::Vpg;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Diagnostics of one update, averaged over its gradient steps where it takes several.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Policy loss (before the step for VPG; mean over minibatches for PPO).
    pub policy_loss: f64,
    /// Full-batch value loss before the update.
    pub value_loss_before: f64,
    /// Full-batch value loss after the update.
    pub value_loss_after: f64,
    /// Mean entropy of the policy on the batch, before the update.
    pub entropy: f64,
    /// Approximate KL divergence `mean((r - 1) - ln r)` between the old and new policy.
    pub approx_kl: f64,
    /// Largest probability ratio `pi(a|s) / pi_old(a|s)` seen during the update.
    pub ratio_max: f64,
    /// Smallest probability ratio seen during the update.
    pub ratio_min: f64,
    /// Fraction of ratios outside `[1 - eps, 1 + eps]` (PPO only).
    pub clip_fraction: Option<f64>,
    /// Mean global L2 norm of the actor's gradients before clipping.
    pub policy_grad_norm: f64,
    /// Mean global L2 norm of the critic's gradients before clipping.
    pub value_grad_norm: f64,
}

/// An update rule: what VPG and PPO do differently.
pub trait PolicyUpdate {
    /// Updates `agent` on `batch`; `rng` shuffles minibatches where the rule uses them.
    ///
    /// Stops with [`NonFinite`] at the first loss or gradient that is NaN or infinite, before
    /// that gradient reaches the optimizer.
    fn update(
        &self,
        agent: &mut Agent,
        batch: &Batch,
        rng: &mut ChaCha8Rng,
    ) -> Result<UpdateStats, NonFinite>;
}

/// The algorithm of a run and its own settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "lowercase", deny_unknown_fields)]
pub enum Algo {
    /// Vanilla policy gradient with K value steps per iteration.
    Vpg(Vpg),
    /// Proximal policy optimisation.
    Ppo(Ppo),
}

impl Algo {
    /// `"vpg"` or `"ppo"`.
    pub fn name(&self) -> &'static str {
        match self {
            Algo::Vpg(_) => "vpg",
            Algo::Ppo(_) => "ppo",
        }
    }

    /// A short label that tells settings apart: `"vpg50"` (with K), `"ppo"`.
    pub fn label(&self) -> String {
        match self {
            Algo::Vpg(v) => format!("vpg{}", v.value_steps),
            Algo::Ppo(_) => "ppo".into(),
        }
    }

    /// Checks the settings, saying what to change.
    pub fn validate(&self, batch_size: usize) -> Result<(), String> {
        match self {
            Algo::Vpg(v) => v.validate(),
            Algo::Ppo(p) => p.validate(batch_size),
        }
    }
}

impl PolicyUpdate for Algo {
    fn update(
        &self,
        agent: &mut Agent,
        batch: &Batch,
        rng: &mut ChaCha8Rng,
    ) -> Result<UpdateStats, NonFinite> {
        match self {
            Algo::Vpg(v) => v.update(agent, batch, rng),
            Algo::Ppo(p) => p.update(agent, batch, rng),
        }
    }
}

/// Ratio statistics of new vs old log-probabilities: `(max r, min r, mean((r - 1) - ln r))`.
pub(crate) fn ratio_stats(log_ratio: &[f32]) -> (f64, f64, f64) {
    let mut max = f64::NEG_INFINITY;
    let mut min = f64::INFINITY;
    let mut kl = 0.0;
    for &lr in log_ratio {
        let lr = lr as f64;
        let r = lr.exp();
        max = max.max(r);
        min = min.min(r);
        kl += (r - 1.0) - lr;
    }
    (max, min, kl / log_ratio.len().max(1) as f64)
}
