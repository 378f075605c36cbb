use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::agent::{finite, scalar};
use super::{Agent, Batch, NonFinite, PolicyUpdate, UpdateStats, ratio_stats};
use crate::tensor::to_f32s;

/// Vanilla policy gradient with `value_steps` full-batch critic steps per iteration
/// ("VPG-repeat-K" in the paper).
///
/// Each update: `value_steps` Adam steps on `mean((V(s) - R)^2)` over the whole batch, then one
/// Adam step on `-mean(log pi(a|s) * A)`, each network's gradient clipped to a global L2 norm.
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
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), String> {
        if self.value_steps == 0 {
            return Err("algo.value_steps must be at least 1 (the paper uses 50 to 100)".into());
        }
        Ok(())
    }
}

impl PolicyUpdate for Vpg {
    fn update(
        &self,
        agent: &mut Agent,
        batch: &Batch,
        _rng: &mut ChaCha8Rng,
    ) -> Result<UpdateStats, NonFinite> {
        let k_total = self.value_steps;
        let mut value_grad_norm = 0.0;
        let mut value_loss_before = 0.0;
        for k in 0..k_total {
            let during = || format!("value step {} of {k_total}", k + 1);
            let loss = agent.value_loss(batch.obs.clone(), batch.returns.clone());
            let mut grads = loss.backward();
            let loss = finite(scalar(loss), "critic", "loss", during)?;
            if k == 0 {
                value_loss_before = loss;
            }
            value_grad_norm += agent.step_critic(&mut grads, during)?;
        }
        let value_loss_after =
            agent.batch_value_loss(batch, || format!("the end of the {k_total} value steps"))?;

        let dist = agent.actor.forward(batch.obs.clone());
        let log_prob = dist.log_prob(batch.actions.clone());
        let entropy = scalar(dist.mean_entropy().detach());
        let loss = (log_prob.clone() * batch.advantages.clone()).mean().neg();
        let mut grads = loss.backward();
        let during = || "the policy step".to_string();
        let policy_loss = finite(scalar(loss), "actor", "loss", during)?;
        let policy_grad_norm = agent.step_actor(&mut grads, during)?;

        let new_log_prob = agent
            .actor
            .forward(batch.obs.clone())
            .log_prob(batch.actions.clone());
        let (ratio_max, ratio_min, approx_kl) =
            ratio_stats(&to_f32s(new_log_prob.detach() - log_prob.detach()));
        Ok(UpdateStats {
            policy_loss,
            value_loss_before,
            value_loss_after,
            entropy,
            approx_kl,
            ratio_max,
            ratio_min,
            clip_fraction: None,
            policy_grad_norm,
            value_grad_norm: value_grad_norm / k_total as f64,
        })
    }
}
