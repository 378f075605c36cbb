use burn::optim::GradientsParams;
use burn::tensor::Tensor;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::agent::{finite, scalar};
use super::{
    ActorLearner, ActorStats, Batch, CriticLearner, CriticStats, NonFinite, PolicyUpdate,
    UpdatePlan, ratio_stats,
};
use crate::flex::policy_grad::{PolicyGrads, vanilla_pg_and_grads};
use crate::nn::{PolicyNetwork, ValueNetwork, gaussian_entropy};
use crate::tensor::to_f32s;

/// Vanilla policy gradient with `value_steps` full-batch critic steps per iteration
/// ("VPG-repeat-K" in the paper).
///
/// Each update: `value_steps` Adam steps on `mean((V(s) - R)^2)` over the whole batch, and one
/// Adam step on `-mean(log pi(a|s) * A)`, each network's gradient clipped to a global L2 norm.
/// With `normalize_advantages` the policy step uses the advantages normalised over the whole
/// batch; with `entropy_coef` the policy loss is less that times the policy's mean entropy.
/// The paper takes the value steps first; the advantages are fixed before either, so the policy
/// step does not depend on them, and critic takes it first (the value steps may then run while
/// the next rollout is collected).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vpg {
    /// Full-batch value steps per iteration (K); the paper's best are 50 to 100.
    pub value_steps: usize,
}

impl Default for Vpg {
    fn default() -> Self {
        Self { value_steps: 50 }
    }
}

impl Vpg {
    /// The paper's VPG-50 ([`Default`]); Burn's builder style: `Vpg::new().with_value_steps(100)`.
    pub fn new() -> Self {
        Self::default()
    }

    /// With `value_steps` value steps per iteration.
    pub fn with_value_steps(self, value_steps: usize) -> Self {
        Self { value_steps }
    }

    /// The most value steps an iteration may take.
    pub const MAX_VALUE_STEPS: usize = 10_000;

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), String> {
        if self.value_steps == 0 || self.value_steps > Self::MAX_VALUE_STEPS {
            return Err(format!(
                "algo.value_steps must be between 1 and {} (got {}; the paper uses 50 to 100)",
                Self::MAX_VALUE_STEPS,
                self.value_steps
            ));
        }
        Ok(())
    }
}

impl PolicyUpdate for Vpg {
    fn plan(&self, _batch_len: usize, _rng: &mut ChaCha8Rng) -> UpdatePlan {
        UpdatePlan::default()
    }

    /// One full-batch Adam step on `-mean(log pi(a|s) * A)`.
    fn update_actor<P: PolicyNetwork>(
        &self,
        learner: &mut ActorLearner<'_, P>,
        batch: &Batch,
        _plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite> {
        let advantages = learner.policy_advantages(batch.advantages.clone());
        let (step, entropy) = policy_gradient(learner, batch, advantages);
        let during = || "the policy step".to_string();
        finite(step.loss, "actor", "loss", during)?;
        let policy_grad_norm = learner.step_params(step.grads, during)?;

        // The log-densities under the stepped policy, without the graph (no gradient needed).
        let new_log_prob = learner
            .actor
            .valid()
            .forward(batch.obs.clone().inner())
            .log_prob(batch.actions.clone().inner());
        let log_ratio: Vec<f32> = to_f32s(new_log_prob)
            .iter()
            .zip(&step.log_prob)
            .map(|(new, old)| new - old)
            .collect();
        let (ratio_max, ratio_min, approx_kl) = ratio_stats(&log_ratio);
        // What the steps left in Burn's autodiff graph (see `crate::nn::release_graph`).
        crate::nn::release_graph(&batch.obs.device());
        Ok(ActorStats {
            policy_loss: step.policy_loss,
            entropy,
            approx_kl,
            ratio_max,
            ratio_min,
            clip_fraction: None,
            policy_grad_norm,
            scalars: Vec::new(),
        })
    }

    /// `value_steps` full-batch Adam steps on `mean((V(s) - R)^2)`.
    fn update_critic<V: ValueNetwork>(
        &self,
        learner: &mut CriticLearner<'_, V>,
        batch: &Batch,
        _plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite> {
        let k_total = self.value_steps;
        let mut value_grad_norm = 0.0;
        let mut value_loss_before = 0.0;
        for k in 0..k_total {
            let during = || format!("value step {} of {k_total}", k + 1);
            let (loss, norm) =
                learner.value_step(batch.obs.clone(), batch.returns.clone(), during)?;
            if k == 0 {
                value_loss_before = loss;
            }
            value_grad_norm += norm;
        }
        let value_loss_after =
            learner.batch_value_loss(batch, || format!("the end of the {k_total} value steps"))?;
        // What the steps left in Burn's autodiff graph (see `crate::nn::release_graph`).
        crate::nn::release_graph(&batch.obs.device());
        Ok(CriticStats {
            value_loss_before,
            value_loss_after,
            value_grad_norm: value_grad_norm / k_total as f64,
            scalars: Vec::new(),
        })
    }
}

/// The policy step's loss and gradient, with the log-densities and the mean entropy before
/// the step: for the built-in Gaussian policy on flex from critic's fused kernel (the same
/// bits as autodiff, without its graph), elsewhere through `loss.backward()`.
fn policy_gradient<P: PolicyNetwork>(
    learner: &ActorLearner<'_, P>,
    batch: &Batch,
    advantages: Tensor<1>,
) -> (PolicyGrads, f64) {
    let actor = &*learner.actor;
    let coef = learner.entropy_coef();
    if let Some(builtin) = learner.fused_actor()
        && let Some(step) =
            vanilla_pg_and_grads(builtin, &batch.obs, &batch.actions, &advantages, coef)
    {
        let log_std = builtin.log_std.as_ref().expect("a Gaussian policy").val();
        return (step, scalar(gaussian_entropy(log_std).detach()));
    }
    let dist = actor.forward(batch.obs.clone());
    let log_prob = dist.log_prob(batch.actions.clone());
    let entropy = scalar(dist.mean_entropy().detach());
    let pg_loss = (log_prob.clone() * advantages).mean().neg();
    let loss = learner.with_entropy_bonus(pg_loss.clone(), &dist);
    let grads = GradientsParams::from_grads(loss.backward(), actor);
    let loss = scalar(loss);
    let step = PolicyGrads {
        loss,
        policy_loss: learner.policy_loss_of(loss, pg_loss),
        log_prob: to_f32s(log_prob.detach()),
        grads,
    };
    (step, entropy)
}
