use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::agent::{finite, scalar};
use super::{
    ActorLearner, ActorStats, Batch, CriticLearner, CriticStats, NonFinite, PolicyUpdate,
    UpdatePlan, ratio_stats,
};
use crate::flex::policy_grad::{SurrogateGrads, clipped_surrogate_and_grads};
use crate::nn::{PolicyNetwork, PolicyOutput, ValueNetwork};
use crate::tensor::to_f32s;
use burn::optim::GradientsParams;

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
    /// The paper's PPO settings ([`Default`]); Burn's builder style:
    /// `Ppo::new().with_minibatch_size(512).with_epochs(2)`.
    pub fn new() -> Self {
        Self::default()
    }

    /// With `epochs` passes over the batch.
    pub fn with_epochs(self, epochs: usize) -> Self {
        Self { epochs, ..self }
    }

    /// With minibatches of `minibatch_size` transitions.
    pub fn with_minibatch_size(self, minibatch_size: usize) -> Self {
        Self {
            minibatch_size,
            ..self
        }
    }

    /// With the clip range `clip_epsilon`.
    pub fn with_clip_epsilon(self, clip_epsilon: f64) -> Self {
        Self {
            clip_epsilon,
            ..self
        }
    }

    /// The most epochs an iteration may take.
    pub const MAX_EPOCHS: usize = 1_000;

    /// Checks the settings against the batch size.
    pub fn validate(&self, batch_size: usize) -> Result<(), String> {
        if self.epochs == 0 || self.epochs > Self::MAX_EPOCHS {
            return Err(format!(
                "algo.epochs must be between 1 and {} (got {}; the paper uses 10)",
                Self::MAX_EPOCHS,
                self.epochs
            ));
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
    /// The minibatches of `plan`: `(epoch, minibatch, the rows it takes)`.
    fn minibatches<'p>(
        &'p self,
        plan: &'p UpdatePlan,
    ) -> impl Iterator<Item = (usize, usize, &'p [i64])> + 'p {
        plan.orders
            .iter()
            .enumerate()
            .flat_map(move |(epoch, order)| {
                order
                    .chunks(self.minibatch_size)
                    .enumerate()
                    .map(move |(m, rows)| (epoch, m, rows))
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

/// A batch's tensor as rows of values on the host, from which minibatches are gathered:
/// copying 64 rows there and making a tensor of them takes a third of the time of a `select`
/// on the (autodiff) device, and gives the same values.
struct HostRows {
    values: Vec<f32>,
    /// Values per row.
    width: usize,
}

impl HostRows {
    /// The values of `t` (`[rows, ...]`), row by row.
    fn of<const D: usize>(t: Tensor<D>) -> Self {
        let rows = t.dims()[0];
        let values = to_f32s(t);
        Self {
            width: values.len() / rows.max(1),
            values,
        }
    }

    /// A tensor of `rows`, `[rows, width]` for `D = 2` and `[rows]` for `D = 1`.
    fn gather<const D: usize>(&self, rows: &[i64], device: &Device) -> Tensor<D> {
        let w = self.width;
        let mut out = Vec::with_capacity(rows.len() * w);
        for r in rows {
            let r = *r as usize;
            out.extend_from_slice(&self.values[r * w..(r + 1) * w]);
        }
        let dims: Vec<usize> = if D == 1 {
            vec![rows.len()]
        } else {
            vec![rows.len(), w]
        };
        Tensor::from_data(TensorData::new(out, dims), device)
    }
}

/// The device minibatches are made on: the batch's without autodiff. The steps treat them as
/// constants either way, and tensors made on an autodiff device take the autodiff graph's
/// global lock, which made the actor's and the critic's steps on two threads wait for each
/// other (`cargo bench --bench ppo_update`: 72 ms for each half at once, 64 and 58 ms without).
fn minibatch_device(batch: &Batch) -> Device {
    batch.obs.device().inner()
}

/// The loss of one minibatch and its gradient: for the built-in policy on flex from critic's
/// fused kernel (the same bits as autodiff, without its graph),
/// elsewhere through `loss.backward()` of [`clipped_surrogate`].
fn surrogate_step<P: PolicyNetwork>(
    learner: &ActorLearner<'_, P>,
    obs: Tensor<2>,
    actions: Tensor<2>,
    adv: Tensor<1>,
    old: Tensor<1>,
    eps: f64,
) -> SurrogateGrads {
    let actor = &*learner.actor;
    let coef = learner.entropy_coef();
    if let Some(builtin) = learner.fused_actor()
        && let Some(step) =
            clipped_surrogate_and_grads(builtin, &obs, &actions, &adv, &old, eps, coef)
    {
        return step;
    }
    let dist = actor.forward(obs);
    let (pg_loss, log_ratio) = clipped_surrogate(&dist, actions, adv, old, eps);
    let loss = learner.with_entropy_bonus(pg_loss.clone(), &dist);
    let grads = GradientsParams::from_grads(loss.backward(), actor);
    let loss = scalar(loss);
    SurrogateGrads {
        loss,
        policy_loss: learner.policy_loss_of(loss, pg_loss),
        log_ratio: to_f32s(log_ratio.detach()),
        grads,
    }
}

/// PPO's clipped surrogate `-mean(min(r A, clip(r, 1 - eps, 1 + eps) A))` of `dist` for
/// `actions`, with `r = exp(log_ratio)` against `old_log_prob`: the loss and the log ratios.
///
/// # Shapes
/// `actions: [batch, act]`, `advantages`, `old_log_prob: [batch]` -> `([1], [batch])`.
pub(crate) fn clipped_surrogate(
    dist: &PolicyOutput,
    actions: Tensor<2>,
    advantages: Tensor<1>,
    old_log_prob: Tensor<1>,
    eps: f64,
) -> (Tensor<1>, Tensor<1>) {
    let log_ratio = dist.log_prob(actions) - old_log_prob;
    let ratio = log_ratio.clone().exp();
    let unclipped = ratio.clone() * advantages.clone();
    let clipped = ratio.clamp(1.0 - eps, 1.0 + eps) * advantages;
    (unclipped.min_pair(clipped).mean().neg(), log_ratio)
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
    fn update_actor<P: PolicyNetwork>(
        &self,
        learner: &mut ActorLearner<'_, P>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite> {
        let device = minibatch_device(batch);
        // Without the graph (`valid`): these need no gradient (see `crate::nn::release_graph`).
        let old_dist = learner.actor.valid().forward(batch.obs.clone().inner());
        let old_log_prob = old_dist.log_prob(batch.actions.clone().inner());
        let entropy = scalar(old_dist.mean_entropy());

        let eps = self.clip_epsilon;
        let (mut policy_loss, mut kl, mut clipped, mut p_norm) = (0.0, 0.0, 0.0, 0.0);
        let (mut ratio_max, mut ratio_min) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut minibatches = 0usize;
        let [obs, actions] = [&batch.obs, &batch.actions].map(|t| HostRows::of(t.clone()));
        let [advantages, old_log_prob] =
            [&batch.advantages, &old_log_prob].map(|t| HostRows::of(t.clone()));
        for (epoch, m, rows) in self.minibatches(plan) {
            let during = || self.during(batch.len, epoch, m);
            let obs = obs.gather::<2>(rows, &device);
            let actions = actions.gather::<2>(rows, &device);
            let adv = learner.policy_advantages(advantages.gather::<1>(rows, &device));
            let old = old_log_prob.gather::<1>(rows, &device);

            let step = surrogate_step(learner, obs, actions, adv, old, eps);
            finite(step.loss, "actor", "loss", during)?;
            p_norm += learner.step_params(step.grads, during)?;
            policy_loss += step.policy_loss;
            let log_ratio = step.log_ratio;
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
        // What the steps left in Burn's autodiff graph (see `crate::nn::release_graph`).
        crate::nn::release_graph(&batch.obs.device());
        Ok(ActorStats {
            policy_loss: policy_loss / m,
            entropy,
            approx_kl: kl / m,
            ratio_max,
            ratio_min,
            clip_fraction: Some(clipped / m),
            policy_grad_norm: p_norm / m,
            scalars: Vec::new(),
        })
    }

    /// An Adam step on `mean((V - R)^2)` of each minibatch (the same minibatches as the
    /// policy's).
    fn update_critic<V: ValueNetwork>(
        &self,
        learner: &mut CriticLearner<'_, V>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite> {
        let device = minibatch_device(batch);
        let value_loss_before =
            learner.batch_value_loss(batch, || "the start of the update".into())?;
        let (mut v_norm, mut minibatches) = (0.0, 0usize);
        let (obs, returns) = (
            HostRows::of(batch.obs.clone()),
            HostRows::of(batch.returns.clone()),
        );
        for (epoch, m, rows) in self.minibatches(plan) {
            let during = || self.during(batch.len, epoch, m);
            let obs = obs.gather::<2>(rows, &device);
            let returns = returns.gather::<1>(rows, &device);
            v_norm += learner.value_step(obs, returns, during)?.1;
            minibatches += 1;
        }
        let value_loss_after =
            learner.batch_value_loss(batch, || "the end of the update".into())?;
        // What the steps left in Burn's autodiff graph (see `crate::nn::release_graph`).
        crate::nn::release_graph(&batch.obs.device());
        Ok(CriticStats {
            value_loss_before,
            value_loss_after,
            value_grad_norm: v_norm / minibatches as f64,
            scalars: Vec::new(),
        })
    }
}
