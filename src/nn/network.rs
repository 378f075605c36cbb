//! What a network must do to be trained by critic: [`PolicyNetwork`] and [`ValueNetwork`].
//!
//! The built-in [`Actor`] and [`Critic`] (tanh MLPs) implement them, and so can any Burn
//! module of yours (`#[derive(Module)]`): give your networks to
//! [`crate::TrainerBuilder::networks`], and the trainer, its checkpoints, resume and
//! [`crate::TrainedPolicy::load_with`] work with them as with the built-in ones. The built-in ones
//! alone have critic's fused CPU kernels (flex); yours train through Burn's autodiff.

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use critic_envs::Space;

use super::{Actor, Critic, PolicyOutput};

/// A policy network: normalised observations `[batch, obs_dim]` to the policy's
/// distribution over actions ([`PolicyOutput`]: a Gaussian mean with a log-std, or logits).
///
/// For a Box action space, return [`PolicyOutput::Gaussian`] with one mean per action value
/// (and one log-std per action value, or [`PolicyOutput::StateDependentGaussian`] with a
/// log-std per observation and action value);
/// for a Discrete one, [`PolicyOutput::Categorical`] with one logit per action. The trainer
/// samples from it, and the update rules differentiate its log-probabilities.
pub trait PolicyNetwork: Module + Sync + 'static {
    /// The action distribution of each observation of the batch.
    fn forward(&self, obs: Tensor<2>) -> PolicyOutput;

    /// The built-in actor, for critic's fused kernels; `None` for every other network.
    #[doc(hidden)]
    fn as_builtin(&self) -> Option<&Actor> {
        None
    }
}

/// A value network: normalised observations `[batch, obs_dim]` to state values `[batch]`.
pub trait ValueNetwork: Module + Sync + 'static {
    /// The value of each observation of the batch.
    fn forward(&self, obs: Tensor<2>) -> Tensor<1>;

    /// The built-in critic, for critic's fused kernels; `None` for every other network.
    #[doc(hidden)]
    fn as_builtin(&self) -> Option<&Critic> {
        None
    }
}

impl PolicyNetwork for Actor {
    fn forward(&self, obs: Tensor<2>) -> PolicyOutput {
        Actor::forward(self, obs)
    }

    fn as_builtin(&self) -> Option<&Actor> {
        Some(self)
    }
}

impl ValueNetwork for Critic {
    fn forward(&self, obs: Tensor<2>) -> Tensor<1> {
        Critic::forward(self, obs)
    }

    fn as_builtin(&self) -> Option<&Critic> {
        Some(self)
    }
}

/// What a network factory ([`crate::TrainerBuilder::networks`]) builds for: the env's
/// observation and action spaces, and the device to put the parameters on. Networks see each
/// observation flattened row-major (`[batch, obs_dim]`); [`NetworkShape::observation_shape`]
/// says how to fold it back (`[H, W, C]` for an image).
#[derive(Clone, Debug)]
pub struct NetworkShape {
    /// Values per observation (the observation space's flat size).
    pub obs_dim: usize,
    /// The env's observation space (a Box), with its shape and bounds.
    pub observation_space: Space,
    /// The env's action space: a Box (a Gaussian policy with `action_space.flat_dim()`
    /// means) or Discrete (`n` logits).
    pub action_space: Space,
    /// The (autodiff) device the networks' parameters must live on.
    pub device: Device,
}

impl NetworkShape {
    /// The shape of one observation, as the env gives it (`[17]` for Hopper, `[H, W, C]` for
    /// an image): a flat row of the networks' input is one such array, row-major.
    pub fn observation_shape(&self) -> Vec<usize> {
        match &self.observation_space {
            Space::Box(b) => b.shape.clone(),
            Space::Discrete(_) => vec![1],
        }
    }

    /// Outputs of a policy's last layer: action values for a Box, actions for Discrete.
    pub fn policy_outputs(&self) -> usize {
        match &self.action_space {
            Space::Box(b) => b.flat_dim(),
            Space::Discrete(n) => *n,
        }
    }
}
