use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::{Device, Tensor};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::mlp::{Mlp, orthogonal_linear};

/// Shape of the value network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CriticConfig {
    /// Widths of the tanh hidden layers.
    pub hidden: Vec<usize>,
}

impl Default for CriticConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
        }
    }
}

impl CriticConfig {
    /// A value network for observations of `obs_dim` values; output layer gain 1.0. Its
    /// parameters get ids of their own (see [`crate::nn::ActorConfig::init`]).
    pub fn init<R: Rng + ?Sized>(&self, obs_dim: usize, rng: &mut R, device: &Device) -> Critic {
        let body = Mlp::new(obs_dim, &self.hidden, rng, device);
        let head = orthogonal_linear(body.d_out(obs_dim), 1, 1.0, rng, device);
        Critic { body, head }
    }
}

/// The value network V(s).
#[derive(Module, Debug)]
pub struct Critic {
    /// Hidden layers.
    pub body: Mlp,
    /// Output layer, one value per observation.
    pub head: Linear,
}

impl Critic {
    /// State values of a batch of (normalised) observations.
    ///
    /// # Shapes
    /// `[batch, obs_dim] -> [batch]`.
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<1> {
        let [batch, _] = obs.dims();
        self.head.forward(self.body.forward(obs)).reshape([batch])
    }
}
