use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer, OptimizerRecord};
use burn::tensor::{Device, Gradients, Tensor, TensorData};

use super::clip::clip_grad_norm;
use crate::nn::{Actor, Critic, PolicyNetwork, PolicyOutput, ValueNetwork};

/// A loss or gradient that is NaN or infinite. The update that met it stopped before the
/// gradient reached the optimizer, so no parameter took a non-finite step.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("the {network}'s {quantity} is {value} at {during}")]
pub struct NonFinite {
    /// `"actor"` or `"critic"`.
    pub network: &'static str,
    /// `"loss"` or `"gradient norm"`.
    pub quantity: &'static str,
    /// The value found.
    pub value: f64,
    /// Where in the update, e.g. `"value step 12 of 50"`.
    pub during: String,
}

/// `value` if finite, else the [`NonFinite`] error for it.
pub(crate) fn finite(
    value: f64,
    network: &'static str,
    quantity: &'static str,
    during: impl FnOnce() -> String,
) -> Result<f64, NonFinite> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(NonFinite {
            network,
            quantity,
            value,
            during: during(),
        })
    }
}

/// The learner's state: actor and critic on an autodiff device, each with its own Adam. The
/// networks are critic's MLPs ([`Actor`], [`Critic`]) unless you bring your own
/// ([`PolicyNetwork`], [`ValueNetwork`]).
pub struct Agent<P = Actor, V = Critic> {
    /// The policy network.
    pub actor: P,
    /// The value network.
    pub critic: V,
    actor_optim: ModuleOptimizer,
    critic_optim: ModuleOptimizer,
    /// Learning rate of the actor's Adam.
    pub policy_lr: f64,
    /// Learning rate of the critic's Adam.
    pub value_lr: f64,
    /// Each network's gradients are clipped to this global L2 norm.
    pub max_grad_norm: f64,
    /// Whether the policy loss normalises its advantages (see
    /// [`ActorLearner::policy_advantages`]); off in [`Agent::new`].
    pub normalize_advantages: bool,
    /// The weight of the entropy bonus in the policy loss (see
    /// [`ActorLearner::with_entropy_bonus`]); 0 in [`Agent::new`].
    pub entropy_coef: f64,
    /// Whether the built-in networks on flex take their gradients from critic's fused
    /// kernels (`TrainConfig::fused_kernels`); true in [`Agent::new`]. Off, they go through
    /// Burn's autodiff of the losses in `critic::algo`, as every other network does.
    pub fused_kernels: bool,
}

impl<P: PolicyNetwork, V: ValueNetwork> Agent<P, V> {
    /// An agent with fresh Adam optimizers (betas 0.9, 0.999; the given epsilon).
    pub fn new(
        actor: P,
        critic: V,
        policy_lr: f64,
        value_lr: f64,
        adam_epsilon: f64,
        max_grad_norm: f64,
    ) -> Self {
        let adam = || crate::flex::adam::adam(adam_epsilon);
        Self {
            actor,
            critic,
            actor_optim: adam(),
            critic_optim: adam(),
            policy_lr,
            value_lr,
            max_grad_norm,
            normalize_advantages: false,
            entropy_coef: 0.0,
            fused_kernels: true,
        }
    }

    /// This agent with each network's optimizer as `policy` and `value` say (`epsilon` for
    /// both), fresh: critic's one-pass Adam on flex for Adam without weight decay, Burn's
    /// `Adam` or `AdamW` otherwise. Call it before the first step.
    pub fn with_optimizers(
        mut self,
        policy: &crate::config::OptimizerConfig,
        value: &crate::config::OptimizerConfig,
        epsilon: f64,
    ) -> Self {
        self.actor_optim = policy.init(epsilon);
        self.critic_optim = value.init(epsilon);
        self
    }

    /// The actor and the critic, each with its Adam, borrowed apart: the two halves of an
    /// update ([`crate::algo::PolicyUpdate::update_actor`] and `update_critic`) touch one
    /// each, so they can run on different threads.
    pub fn split(&mut self) -> (ActorLearner<'_, P>, CriticLearner<'_, V>) {
        (
            ActorLearner {
                actor: &mut self.actor,
                optim: &mut self.actor_optim,
                lr: self.policy_lr,
                max_grad_norm: self.max_grad_norm,
                normalize_advantages: self.normalize_advantages,
                entropy_coef: self.entropy_coef,
                fused_kernels: self.fused_kernels,
            },
            CriticLearner {
                critic: &mut self.critic,
                optim: &mut self.critic_optim,
                lr: self.value_lr,
                max_grad_norm: self.max_grad_norm,
                fused_kernels: self.fused_kernels,
            },
        )
    }

    /// Full-batch mean squared error of the critic against `returns`.
    ///
    /// # Shapes
    /// `obs: [batch, obs_dim]`, `returns: [batch]` -> `[1]`.
    pub fn value_loss(&self, obs: Tensor<2>, returns: Tensor<1>) -> Tensor<1> {
        value_loss(&self.critic, obs, returns)
    }

    /// The full-batch value loss of `batch`, without gradients, as a number; an error if it
    /// is not finite (`during` names the place in the update).
    pub fn batch_value_loss(
        &self,
        batch: &Batch,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        batch_value_loss(&self.critic, batch, during)
    }

    /// Clips the actor's gradients in `grads` and takes one Adam step; returns the norm before
    /// clipping. A non-finite norm is an error and the step is not taken; `during` names the
    /// place in the update for the message.
    pub fn step_actor(
        &mut self,
        grads: &mut Gradients,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        self.split().0.step(grads, during)
    }

    /// Clips the critic's gradients in `grads` and takes one Adam step; returns the norm before
    /// clipping. A non-finite norm is an error and the step is not taken.
    pub fn step_critic(
        &mut self,
        grads: &mut Gradients,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        self.split().1.step(grads, during)
    }

    /// The Adam states of the actor and the critic, for a checkpoint.
    pub fn optimizer_records(&self) -> (OptimizerRecord, OptimizerRecord) {
        (self.actor_optim.to_record(), self.critic_optim.to_record())
    }

    /// Replaces both Adam states with those of a checkpoint (the networks must have been
    /// loaded from the same checkpoint, so that parameter ids match).
    pub fn load_optimizer_records(&mut self, actor: OptimizerRecord, critic: OptimizerRecord) {
        let take = |o: &mut ModuleOptimizer| std::mem::replace(o, AdamConfig::new().init());
        self.actor_optim = take(&mut self.actor_optim).load_record(actor);
        self.critic_optim = take(&mut self.critic_optim).load_record(critic);
    }
}

/// One step of `network` (named `name` in errors): the gradients `params`, clipped to global
/// norm `max_norm`, then Adam at `lr`; returns the norm before clipping, or an error (and no
/// step) when it is not finite.
fn adam_step<M: burn::module::Module>(
    network: &mut M,
    optim: &mut ModuleOptimizer,
    lr: f64,
    max_norm: f64,
    mut params: GradientsParams,
    name: &'static str,
    during: impl FnOnce() -> String,
) -> Result<f64, NonFinite> {
    let norm = clip_grad_norm(&*network, &mut params, max_norm);
    finite(norm, name, "gradient norm", during)?;
    *network = optim.step(lr, network.clone(), params);
    Ok(norm)
}

fn value_loss<V: ValueNetwork>(critic: &V, obs: Tensor<2>, returns: Tensor<1>) -> Tensor<1> {
    (critic.forward(obs) - returns).powi_scalar(2).mean()
}

fn batch_value_loss<V: ValueNetwork>(
    critic: &V,
    batch: &Batch,
    during: impl FnOnce() -> String,
) -> Result<f64, NonFinite> {
    // Without the graph (`valid`): no gradient is needed (see `crate::nn::release_graph`).
    let (obs, returns) = (batch.obs.clone().inner(), batch.returns.clone().inner());
    let loss = value_loss(&critic.valid(), obs, returns);
    finite(scalar(loss), "critic", "loss", during)
}

/// The actor and its Adam, borrowed from an [`Agent`] by [`Agent::split`].
pub struct ActorLearner<'a, P = Actor> {
    /// The policy network.
    pub actor: &'a mut P,
    optim: &'a mut ModuleOptimizer,
    lr: f64,
    max_grad_norm: f64,
    normalize_advantages: bool,
    entropy_coef: f64,
    fused_kernels: bool,
}

impl<P: PolicyNetwork> ActorLearner<'_, P> {
    /// The built-in actor, where its gradients come from critic's fused kernels (it is the
    /// built-in one, and `fused_kernels` is on); `None` means Burn's autodiff of the loss.
    pub(crate) fn fused_actor(&self) -> Option<&Actor> {
        self.actor.as_builtin().filter(|_| self.fused_kernels)
    }

    /// The loss a policy step minimises: `policy_loss - entropy_coef * mean entropy of dist`
    /// (the policy's distribution on the same observations), or `policy_loss` itself when
    /// `entropy_coef` is 0.
    pub fn with_entropy_bonus(&self, policy_loss: Tensor<1>, dist: &PolicyOutput) -> Tensor<1> {
        if self.entropy_coef == 0.0 {
            policy_loss
        } else {
            policy_loss - dist.mean_entropy().mul_scalar(self.entropy_coef)
        }
    }

    /// The policy loss without the entropy bonus, as a number, given the value `loss` of
    /// [`ActorLearner::with_entropy_bonus`] of `policy_loss` (the same when there is no bonus).
    pub fn policy_loss_of(&self, loss: f64, policy_loss: Tensor<1>) -> f64 {
        if self.entropy_coef == 0.0 {
            loss
        } else {
            scalar(policy_loss.detach())
        }
    }

    /// The advantages the policy loss uses for `advantages` (a minibatch's, or the whole
    /// batch's): as they are, or normalised by [`normalize_advantages`] when the agent's
    /// `normalize_advantages` is on.
    pub fn policy_advantages(&self, advantages: Tensor<1>) -> Tensor<1> {
        if self.normalize_advantages {
            normalize_advantages(advantages)
        } else {
            advantages
        }
    }

    /// Clips the actor's gradients in `grads` and takes one Adam step; returns the norm before
    /// clipping. A non-finite norm is an error and the step is not taken; `during` names the
    /// place in the update for the message.
    pub fn step(
        &mut self,
        grads: &mut Gradients,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        let params = GradientsParams::from_module(grads, &*self.actor);
        self.step_params(params, during)
    }

    /// [`ActorLearner::step`] with the gradients taken out of the graph already (as
    /// [`crate::flex::policy_grad::clipped_surrogate_and_grads`] and [`crate::flex::policy_grad::vanilla_pg_and_grads`] give
    /// them).
    pub fn step_params(
        &mut self,
        params: GradientsParams,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        let (lr, max_norm) = (self.lr, self.max_grad_norm);
        adam_step(
            self.actor, self.optim, lr, max_norm, params, "actor", during,
        )
    }

    /// The weight of the entropy bonus in the policy loss (0: none).
    pub fn entropy_coef(&self) -> f64 {
        self.entropy_coef
    }
}

/// The critic and its Adam, borrowed from an [`Agent`] by [`Agent::split`]; it can be sent to
/// another thread while the actor is used on this one.
pub struct CriticLearner<'a, V = Critic> {
    /// The value network.
    pub critic: &'a mut V,
    optim: &'a mut ModuleOptimizer,
    lr: f64,
    max_grad_norm: f64,
    fused_kernels: bool,
}

impl<V: ValueNetwork> CriticLearner<'_, V> {
    /// Mean squared error of the critic against `returns`: see [`Agent::value_loss`].
    pub fn value_loss(&self, obs: Tensor<2>, returns: Tensor<1>) -> Tensor<1> {
        value_loss(self.critic, obs, returns)
    }

    /// The full-batch value loss of `batch` as a number: see [`Agent::batch_value_loss`].
    pub fn batch_value_loss(
        &self,
        batch: &Batch,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        batch_value_loss(self.critic, batch, during)
    }

    /// Clips the critic's gradients in `grads` and takes one Adam step; returns the norm before
    /// clipping. A non-finite norm is an error and the step is not taken.
    pub fn step(
        &mut self,
        grads: &mut Gradients,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        let params = GradientsParams::from_module(grads, &*self.critic);
        self.step_params(params, during)
    }

    /// One step on the value loss of `obs` against `returns`: the loss, its gradient, clipping
    /// and Adam. Returns the loss (before the step) and the gradient norm before clipping; a
    /// non-finite loss or norm is an error and the step is not taken.
    ///
    /// For the built-in critic on flex the gradient comes from critic's fused kernel (the same
    /// bits as autodiff, without its graph); elsewhere from `loss.backward()`.
    pub fn value_step(
        &mut self,
        obs: Tensor<2>,
        returns: Tensor<1>,
        during: impl Fn() -> String,
    ) -> Result<(f64, f64), NonFinite> {
        let builtin = self.critic.as_builtin().filter(|_| self.fused_kernels);
        let fused = builtin.and_then(|critic| {
            crate::flex::value_grad::value_loss_and_grads(critic, &obs, &returns)
        });
        let (loss, params) = match fused {
            Some(computed) => computed,
            None => {
                let loss = self.value_loss(obs, returns);
                let grads = loss.backward();
                let params = GradientsParams::from_grads(grads, &*self.critic);
                (scalar(loss), params)
            }
        };
        let loss = finite(loss, "critic", "loss", &during)?;
        Ok((loss, self.step_params(params, during)?))
    }

    fn step_params(
        &mut self,
        params: GradientsParams,
        during: impl FnOnce() -> String,
    ) -> Result<f64, NonFinite> {
        let (lr, max_norm) = (self.lr, self.max_grad_norm);
        adam_step(
            self.critic,
            self.optim,
            lr,
            max_norm,
            params,
            "critic",
            during,
        )
    }
}

/// A batch of transitions as tensors on the agent's (autodiff) device.
#[derive(Clone, Debug)]
pub struct Batch {
    /// Normalised observations, `[len, obs_dim]`.
    pub obs: Tensor<2>,
    /// Raw sampled actions, `[len, act_dim]`.
    pub actions: Tensor<2>,
    /// GAE advantages, `[len]`.
    pub advantages: Tensor<1>,
    /// Value targets, `[len]`.
    pub returns: Tensor<1>,
    /// Number of transitions.
    pub len: usize,
}

impl Batch {
    /// Puts flat, row-major data on `device`.
    ///
    /// # Panics
    /// If the lengths do not agree.
    pub fn new(
        obs: &[f32],
        actions: &[f32],
        advantages: &[f64],
        returns: &[f64],
        device: &Device,
    ) -> Self {
        let len = advantages.len();
        assert!(
            len > 0
                && returns.len() == len
                && obs.len().is_multiple_of(len)
                && actions.len().is_multiple_of(len)
        );
        let f32s = |v: &[f64]| v.iter().map(|x| *x as f32).collect::<Vec<_>>();
        Self {
            obs: Tensor::from_data(
                TensorData::new(obs.to_vec(), [len, obs.len() / len]),
                device,
            ),
            actions: Tensor::from_data(
                TensorData::new(actions.to_vec(), [len, actions.len() / len]),
                device,
            ),
            advantages: Tensor::from_data(TensorData::new(f32s(advantages), [len]), device),
            returns: Tensor::from_data(TensorData::new(f32s(returns), [len]), device),
            len,
        }
    }
}

/// Added to the standard deviation in [`normalize_advantages`] (CleanRL's 1e-8).
pub const ADVANTAGE_EPSILON: f64 = 1e-8;

/// CleanRL's advantage normalisation: `(A - mean(A)) / (std(A) + 1e-8)`, with the unbiased
/// standard deviation (`n - 1` in the denominator, as torch's `Tensor.std()`), computed in
/// `f64`. The result is on `advantages`' device, without gradient.
///
/// # Panics
/// If `advantages` has fewer than 2 elements (the unbiased std is undefined; the config
/// refuses minibatches of 1 with `normalize_advantages`).
pub fn normalize_advantages(advantages: Tensor<1>) -> Tensor<1> {
    let device = advantages.device();
    let a = crate::tensor::to_f64s(advantages);
    let n = a.len();
    assert!(
        n >= 2,
        "advantage normalisation needs at least 2 advantages, got {n}"
    );
    let mean = a.iter().sum::<f64>() / n as f64;
    let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let scale = var.sqrt() + ADVANTAGE_EPSILON;
    let out: Vec<f32> = a.iter().map(|x| ((x - mean) / scale) as f32).collect();
    Tensor::from_data(TensorData::new(out, [n]), &device)
}

/// Reads a one-element tensor as `f64`.
pub(crate) fn scalar(t: Tensor<1>) -> f64 {
    t.into_scalar::<f32>() as f64
}
