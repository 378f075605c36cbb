use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::agent::{finite, scalar};
use super::{
    ActorLearner, ActorStats, Batch, CriticLearner, CriticStats, NonFinite, PolicyUpdate,
    UpdatePlan, ratio_stats,
};
use crate::tensor::to_f32s;

/// Proximal policy optimisation with the clipped surrogate objective, as the paper's baseline.
///
/// Each update: `epochs` passes over the batch in shuffled minibatches; on each minibatch one
/// Adam step for the actor on `-mean(min(r A, clip(r, 1 - eps, 1 + eps) A))` and one for the
/// critic on `mean((V - R)^2)`, each network's gradient clipped to a global L2 norm. With
/// `normalize_advantages` each minibatch's advantages are normalised on their own (CleanRL);
/// the value targets never are. With `entropy_coef` each minibatch's policy loss is less that
/// times the policy's mean entropy on the minibatch.
///
/// Actor and critic share no parameters, so the gradient of the summed loss is each loss's own
/// gradient: critic takes the actor's steps over all minibatches, then the critic's over the
/// same minibatches (drawn up front, [`PolicyUpdate::plan`]), which gives the same networks as
/// interleaving them and lets the critic's steps run while the next rollout is collected.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ppo {
    /// Passes over the batch per iteration.
    pub epochs: usize,
    /// Transitions per minibatch.
    pub minibatch_size: usize,
    /// Clip range epsilon of the probability ratio.
    pub clip_epsilon: f64,
}

impl Default for Ppo {
    fn default() -> Self {
        Self {
            epochs: 10,
            minibatch_size: 64,
            clip_epsilon: 0.2,
        }
    }
}

impl Ppo {
    /// Checks the settings against the batch size.
    pub fn validate(&self, batch_size: usize) -> Result<(), String> {
        if self.epochs == 0 {
            return Err("algo.epochs must be at least 1 (the paper uses 10)".into());
        }
        if self.minibatch_size == 0 || self.minibatch_size > batch_size {
            return Err(format!(
                "algo.minibatch_size must be between 1 and the batch size num_envs * num_steps = {batch_size} (the paper uses 64)"
            ));
        }
        if !(self.clip_epsilon > 0.0 && self.clip_epsilon < 1.0) {
            return Err("algo.clip_epsilon must lie in (0, 1) (the paper uses 0.2)".into());
        }
        Ok(())
    }
}

impl Ppo {
    /// The minibatches of `plan`: `(epoch, minibatch, indices as a tensor)`.
    fn minibatches<'p>(
        &'p self,
        plan: &'p UpdatePlan,
        device: &'p Device,
    ) -> impl Iterator<Item = (usize, usize, Tensor<1, Int>)> + 'p {
        plan.orders
            .iter()
            .enumerate()
            .flat_map(move |(epoch, order)| {
                order
                    .chunks(self.minibatch_size)
                    .enumerate()
                    .map(move |(m, chunk)| {
                        let idx = Tensor::<1, Int>::from_data(
                            TensorData::new(chunk.to_vec(), [chunk.len()]),
                            device,
                        );
                        (epoch, m, idx)
                    })
            })
    }

    /// The place of a minibatch in the update, for error messages.
    fn during(&self, batch_len: usize, epoch: usize, m: usize) -> String {
        format!(
            "minibatch {} of {} in epoch {} of {}",
            m + 1,
            batch_len.div_ceil(self.minibatch_size),
            epoch + 1,
            self.epochs
        )
    }
}

impl PolicyUpdate for Ppo {
    /// A shuffle of the batch for each epoch, each shuffling the previous epoch's order.
    fn plan(&self, batch_len: usize, rng: &mut ChaCha8Rng) -> UpdatePlan {
        let mut order: Vec<i64> = (0..batch_len as i64).collect();
        let orders = (0..self.epochs)
            .map(|_| {
                order.shuffle(rng);
                order.clone()
            })
            .collect();
        UpdatePlan { orders }
    }

    /// An Adam step on the clipped surrogate of each minibatch.
    fn update_actor(
        &self,
        learner: &mut ActorLearner<'_>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite> {
        let device = batch.obs.device();
        let old_dist = learner.actor.forward(batch.obs.clone());
        let old_log_prob = old_dist.log_prob(batch.actions.clone()).detach();
        let entropy = scalar(old_dist.mean_entropy().detach());

        let eps = self.clip_epsilon;
        let (mut policy_loss, mut kl, mut clipped, mut p_norm) = (0.0, 0.0, 0.0, 0.0);
        let (mut ratio_max, mut ratio_min) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut minibatches = 0usize;
        for (epoch, m, idx) in self.minibatches(plan, &device) {
            let during = || self.during(batch.len, epoch, m);
            let obs = batch.obs.clone().select(0, idx.clone());
            let actions = batch.actions.clone().select(0, idx.clone());
            let adv = learner.policy_advantages(batch.advantages.clone().select(0, idx.clone()));
            let old = old_log_prob.clone().select(0, idx);

            let dist = learner.actor.forward(obs);
            let log_ratio = dist.log_prob(actions) - old;
            let ratio = log_ratio.clone().exp();
            let unclipped = ratio.clone() * adv.clone();
            let clipped_obj = ratio.clone().clamp(1.0 - eps, 1.0 + eps) * adv;
            let pg_loss = unclipped.min_pair(clipped_obj).mean().neg();
            let loss = learner.with_entropy_bonus(pg_loss.clone(), &dist);
            let mut grads = loss.backward();
            let loss = finite(scalar(loss), "actor", "loss", during)?;
            let pg = learner.policy_loss_of(loss, pg_loss);
            p_norm += learner.step(&mut grads, during)?;

            policy_loss += pg;
            let log_ratio = to_f32s(log_ratio.detach());
            let (mx, mn, k) = ratio_stats(&log_ratio);
            ratio_max = ratio_max.max(mx);
            ratio_min = ratio_min.min(mn);
            kl += k;
            clipped += log_ratio
                .iter()
                .filter(|lr| ((**lr as f64).exp() - 1.0).abs() > eps)
                .count() as f64
                / log_ratio.len() as f64;
            minibatches += 1;
        }
        let m = minibatches as f64;
        Ok(ActorStats {
            policy_loss: policy_loss / m,
            entropy,
            approx_kl: kl / m,
            ratio_max,
            ratio_min,
            clip_fraction: Some(clipped / m),
            policy_grad_norm: p_norm / m,
        })
    }

    /// An Adam step on `mean((V - R)^2)` of each minibatch (the same minibatches as the
    /// policy's).
    fn update_critic(
        &self,
        learner: &mut CriticLearner<'_>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite> {
        let device = batch.obs.device();
        let value_loss_before =
            learner.batch_value_loss(batch, || "the start of the update".into())?;
        let (mut v_norm, mut minibatches) = (0.0, 0usize);
        for (epoch, m, idx) in self.minibatches(plan, &device) {
            let during = || self.during(batch.len, epoch, m);
            let obs = batch.obs.clone().select(0, idx.clone());
            let returns = batch.returns.clone().select(0, idx);
            v_norm += learner.value_step(obs, returns, during)?.1;
            minibatches += 1;
        }
        let value_loss_after =
            learner.batch_value_loss(batch, || "the end of the update".into())?;
        Ok(CriticStats {
            value_loss_before,
            value_loss_after,
            value_grad_norm: v_norm / minibatches as f64,
        })
    }
}
