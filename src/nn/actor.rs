use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor};
use critic_envs::{Action, Space};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::distribution::{
    categorical_entropy, categorical_log_prob, gaussian_entropy, gaussian_log_prob,
};
use super::init::{standard_normal, unit};
use super::mlp::{Mlp, orthogonal_linear};
use crate::tensor::to_f32s;

/// Shape and initialisation of the policy network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorConfig {
    /// Widths of the tanh hidden layers.
    pub hidden: Vec<usize>,
    /// Initial value of the Gaussian's state-independent log standard deviation.
    pub log_std_init: f64,
}

impl Default for ActorConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            log_std_init: -0.5,
        }
    }
}

impl ActorConfig {
    /// A policy for observations of `obs_dim` values and actions of `action_space`: Gaussian
    /// for a Box, categorical for Discrete. Its parameters get ids of their own (a trainer
    /// renumbers them in a fixed order, for byte-identical checkpoints).
    pub fn init<R: Rng + ?Sized>(
        &self,
        obs_dim: usize,
        action_space: &Space,
        rng: &mut R,
        device: &Device,
    ) -> Actor {
        let body = Mlp::new(obs_dim, &self.hidden, rng, device);
        let d = body.d_out(obs_dim);
        let (outputs, log_std) = match action_space {
            Space::Box(b) => {
                let n = b.flat_dim();
                let log_std = Tensor::<1>::full([n], self.log_std_init, device);
                (n, Some(Param::from_tensor(log_std)))
            }
            Space::Discrete(n) => (*n, None),
        };
        let head = orthogonal_linear(d, outputs, 0.01, rng, device);
        Actor {
            body,
            head,
            log_std,
        }
    }
}

/// The policy's distribution over actions for a batch of observations.
// Short-lived values, made and consumed within one forward pass: boxing buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum PolicyOutput {
    /// Diagonal Gaussian: a mean per observation and one state-independent log-std.
    Gaussian {
        /// `[batch, act]`.
        mean: Tensor<2>,
        /// `[act]`.
        log_std: Tensor<1>,
    },
    /// Categorical over `n` actions.
    Categorical {
        /// `[batch, n]`.
        logits: Tensor<2>,
    },
}

impl PolicyOutput {
    /// Log-probability of `actions`: raw Gaussian samples `[batch, act]`, or indices stored as
    /// floats `[batch, 1]` for a categorical.
    ///
    /// # Shapes
    /// `[batch, act] -> [batch]`.
    pub fn log_prob(&self, actions: Tensor<2>) -> Tensor<1> {
        match self {
            PolicyOutput::Gaussian { mean, log_std } => {
                gaussian_log_prob(mean.clone(), log_std.clone(), actions)
            }
            PolicyOutput::Categorical { logits } => {
                let [batch, _] = actions.dims();
                categorical_log_prob(logits.clone(), actions.reshape([batch]).int())
            }
        }
    }

    /// Samples one action per row: the raw samples as the buffer stores them (`[batch, act]`,
    /// a discrete index as a float; Gaussian samples are not clipped) and the env actions.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> (Vec<f32>, Vec<Action>) {
        match self {
            PolicyOutput::Gaussian { mean, log_std } => {
                let [n, act] = mean.dims();
                let mean = to_f32s(mean.clone());
                let std: Vec<f64> = to_f32s(log_std.clone())
                    .iter()
                    .map(|l| (*l as f64).exp())
                    .collect();
                let noise = standard_normal(rng, n * act);
                let raw: Vec<f32> = (0..n * act)
                    .map(|k| (mean[k] as f64 + std[k % act] * noise[k]) as f32)
                    .collect();
                let actions = raw
                    .chunks(act)
                    .map(|a| Action::Box(a.iter().map(|x| *x as f64).collect()))
                    .collect();
                (raw, actions)
            }
            PolicyOutput::Categorical { logits } => {
                let [_, k] = logits.dims();
                let choices: Vec<usize> = to_f32s(logits.clone())
                    .chunks(k)
                    .map(|row| {
                        // Inverse-CDF draw from the softmax of the row.
                        let max = row.iter().fold(f32::NEG_INFINITY, |m, x| m.max(*x)) as f64;
                        let weights: Vec<f64> =
                            row.iter().map(|x| (*x as f64 - max).exp()).collect();
                        let u = unit(rng) * weights.iter().sum::<f64>();
                        let mut acc = 0.0;
                        weights
                            .iter()
                            .position(|w| {
                                acc += w;
                                u < acc
                            })
                            .unwrap_or(k - 1)
                    })
                    .collect();
                (
                    choices.iter().map(|c| *c as f32).collect(),
                    choices.into_iter().map(Action::Discrete).collect(),
                )
            }
        }
    }

    /// The deterministic action of each row: the Gaussian mean, or the most likely discrete
    /// action (the first on ties).
    pub fn mode(&self) -> Vec<Action> {
        match self {
            PolicyOutput::Gaussian { mean, .. } => {
                let [_, act] = mean.dims();
                to_f32s(mean.clone())
                    .chunks(act)
                    .map(|a| Action::Box(a.iter().map(|x| *x as f64).collect()))
                    .collect()
            }
            PolicyOutput::Categorical { logits } => {
                let [_, k] = logits.dims();
                to_f32s(logits.clone())
                    .chunks(k)
                    .map(|row| {
                        Action::Discrete(
                            row.iter()
                                .enumerate()
                                .fold(0, |best, (i, x)| if *x > row[best] { i } else { best }),
                        )
                    })
                    .collect()
            }
        }
    }

    /// Mean entropy over the batch.
    ///
    /// # Shapes
    /// `-> [1]`.
    pub fn mean_entropy(&self) -> Tensor<1> {
        match self {
            PolicyOutput::Gaussian { log_std, .. } => gaussian_entropy(log_std.clone()),
            PolicyOutput::Categorical { logits } => categorical_entropy(logits.clone()).mean(),
        }
    }
}

/// The policy network: an MLP body and a head giving a Gaussian mean (no tanh) or logits.
#[derive(Module, Debug)]
pub struct Actor {
    /// Hidden layers.
    pub body: Mlp,
    /// Output layer: action mean (Box) or logits (Discrete).
    pub head: Linear,
    /// State-independent log standard deviation, for Box actions only.
    pub log_std: Option<Param<Tensor<1>>>,
}

impl Actor {
    /// The action distribution for a batch of (normalised) observations.
    ///
    /// # Shapes
    /// `obs: [batch, obs_dim]`.
    pub fn forward(&self, obs: Tensor<2>) -> PolicyOutput {
        let out = self.head.forward(self.body.forward(obs));
        match &self.log_std {
            Some(log_std) => PolicyOutput::Gaussian {
                mean: out,
                log_std: log_std.val(),
            },
            None => PolicyOutput::Categorical { logits: out },
        }
    }

    /// Whether actions are continuous (Gaussian) rather than discrete.
    pub fn is_gaussian(&self) -> bool {
        self.log_std.is_some()
    }
}
