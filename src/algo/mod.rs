//! The update step of each algorithm. Everything else (rollout, GAE, normalisation, logging)
//! is shared and lives in [`crate::trainer`].
//!
//! Both algorithms work on one [`Batch`] of transitions and on an [`Agent`] (actor, critic and
//! their Adam optimizers), and return [`UpdateStats`].
//!
//! An update has two halves that share nothing but the batch and the [`UpdatePlan`] drawn
//! before either starts: the policy's steps ([`PolicyUpdate::update_actor`]) and the critic's
//! ([`PolicyUpdate::update_critic`]). The advantages are fixed before the update, so the
//! policy's steps do not depend on the critic's; the trainer can therefore run the critic's
//! steps on another thread while it collects the next rollout (`overlap`).

mod adam;
mod agent;
mod clip;
mod ppo;
mod vpg;

pub use adam::{FusedAdam, adam};
pub use agent::{
    ADVANTAGE_EPSILON, ActorLearner, Agent, Batch, CriticLearner, NonFinite, normalize_advantages,
};
pub use clip::clip_grad_norm;
pub use ppo::Ppo;
#[cfg(test)]
pub(crate) use ppo::clipped_surrogate;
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

impl UpdateStats {
    /// The update from its two halves' results. When a half stopped, its error; when both
    /// did, the critic's, which the paper's order (value steps first) would have met first.
    pub fn of_halves(
        actor: Result<ActorStats, NonFinite>,
        critic: Result<CriticStats, NonFinite>,
    ) -> Result<Self, NonFinite> {
        match (actor, critic) {
            (Ok(actor), Ok(critic)) => Ok(Self::of(actor, critic)),
            (_, Err(critic_error)) => Err(critic_error),
            (Err(actor_error), Ok(_)) => Err(actor_error),
        }
    }

    /// The diagnostics of an update from those of its two halves.
    pub fn of(actor: ActorStats, critic: CriticStats) -> Self {
        Self {
            policy_loss: actor.policy_loss,
            value_loss_before: critic.value_loss_before,
            value_loss_after: critic.value_loss_after,
            entropy: actor.entropy,
            approx_kl: actor.approx_kl,
            ratio_max: actor.ratio_max,
            ratio_min: actor.ratio_min,
            clip_fraction: actor.clip_fraction,
            policy_grad_norm: actor.policy_grad_norm,
            value_grad_norm: critic.value_grad_norm,
        }
    }
}

/// Diagnostics of the policy's half of an update (see [`UpdateStats`] for each field).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ActorStats {
    /// See [`UpdateStats::policy_loss`].
    pub policy_loss: f64,
    /// See [`UpdateStats::entropy`].
    pub entropy: f64,
    /// See [`UpdateStats::approx_kl`].
    pub approx_kl: f64,
    /// See [`UpdateStats::ratio_max`].
    pub ratio_max: f64,
    /// See [`UpdateStats::ratio_min`].
    pub ratio_min: f64,
    /// See [`UpdateStats::clip_fraction`].
    pub clip_fraction: Option<f64>,
    /// See [`UpdateStats::policy_grad_norm`].
    pub policy_grad_norm: f64,
}

/// Diagnostics of the critic's half of an update (see [`UpdateStats`] for each field).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CriticStats {
    /// See [`UpdateStats::value_loss_before`].
    pub value_loss_before: f64,
    /// See [`UpdateStats::value_loss_after`].
    pub value_loss_after: f64,
    /// See [`UpdateStats::value_grad_norm`].
    pub value_grad_norm: f64,
}

/// What an update draws from the run's RNG before it starts, so that its two halves can run
/// apart and still see the same minibatches: PPO's shuffled order of the batch for each
/// epoch (VPG draws nothing).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdatePlan {
    /// For each epoch, the batch's indices in the order its minibatches take them.
    pub orders: Vec<Vec<i64>>,
}

/// An update rule: what VPG and PPO do differently.
pub trait PolicyUpdate {
    /// Draws what the update needs from `rng` (PPO's minibatch orders) for a batch of
    /// `batch_len` transitions.
    fn plan(&self, batch_len: usize, rng: &mut ChaCha8Rng) -> UpdatePlan;

    /// The policy's steps on `batch`.
    ///
    /// Stops with [`NonFinite`] at the first loss or gradient that is NaN or infinite, before
    /// that gradient reaches the optimizer. (When both halves stop, the critic's error is the
    /// one reported: see [`UpdateStats::of_halves`].)
    fn update_actor(
        &self,
        actor: &mut ActorLearner<'_>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite>;

    /// The critic's steps on `batch`, with the full-batch value loss before and after them.
    ///
    /// Stops with [`NonFinite`] like [`PolicyUpdate::update_actor`].
    fn update_critic(
        &self,
        critic: &mut CriticLearner<'_>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite>;

    /// The whole update, in one thread: the plan, the policy's steps, the critic's steps.
    /// `rng` shuffles minibatches where the rule uses them.
    fn update(
        &self,
        agent: &mut Agent,
        batch: &Batch,
        rng: &mut ChaCha8Rng,
    ) -> Result<UpdateStats, NonFinite> {
        let plan = self.plan(batch.len, rng);
        let (mut actor, mut critic) = agent.split();
        let actor = self.update_actor(&mut actor, batch, &plan);
        let stats = UpdateStats::of_halves(actor, self.update_critic(&mut critic, batch, &plan));
        // The optimizer's steps left dead nodes in Burn's autodiff graph (see
        // `crate::nn::release_graph`).
        crate::nn::release_graph(&batch.obs.device());
        stats
    }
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

    /// The name figures and tables use: `VPG-50`, `PPO`.
    pub fn display_name(&self) -> String {
        match self {
            Algo::Vpg(v) => format!("VPG-{}", v.value_steps),
            Algo::Ppo(_) => "PPO".into(),
        }
    }

    /// Gradient steps the policy takes per iteration on a batch of `batch_size`: one for VPG,
    /// `epochs * ceil(batch_size / minibatch_size)` for PPO.
    pub fn policy_steps(&self, batch_size: usize) -> u64 {
        match self {
            Algo::Vpg(_) => 1,
            Algo::Ppo(p) => (p.epochs * batch_size.div_ceil(p.minibatch_size.max(1))) as u64,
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
    fn plan(&self, batch_len: usize, rng: &mut ChaCha8Rng) -> UpdatePlan {
        match self {
            Algo::Vpg(v) => v.plan(batch_len, rng),
            Algo::Ppo(p) => p.plan(batch_len, rng),
        }
    }

    fn update_actor(
        &self,
        actor: &mut ActorLearner<'_>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite> {
        match self {
            Algo::Vpg(v) => v.update_actor(actor, batch, plan),
            Algo::Ppo(p) => p.update_actor(actor, batch, plan),
        }
    }

    fn update_critic(
        &self,
        critic: &mut CriticLearner<'_>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite> {
        match self {
            Algo::Vpg(v) => v.update_critic(critic, batch, plan),
            Algo::Ppo(p) => p.update_critic(critic, batch, plan),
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

#[cfg(test)]
mod tests;
