use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor};
use critic_envs::{Action, Space};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::distribution::{
    HALF_LN_2PI, categorical_entropy, categorical_log_prob, gaussian_entropy, gaussian_log_prob,
    state_dependent_gaussian_log_prob,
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
    /// Diagonal Gaussian with a log-std per observation, as a network head computes it (SB3's
    /// `use_sde`-free "state-dependent std" policies, SAC-style heads).
    StateDependentGaussian {
        /// `[batch, act]`.
        mean: Tensor<2>,
        /// `[batch, act]`.
        log_std: Tensor<2>,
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
            PolicyOutput::StateDependentGaussian { mean, log_std } => {
                state_dependent_gaussian_log_prob(mean.clone(), log_std.clone(), actions)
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
                (raw.clone(), box_actions(&raw, act))
            }
            PolicyOutput::StateDependentGaussian { mean, log_std } => {
                let [n, act] = mean.dims();
                let (mean, log_std) = (to_f32s(mean.clone()), to_f32s(log_std.clone()));
                let noise = standard_normal(rng, n * act);
                let raw: Vec<f32> = (0..n * act)
                    .map(|k| (mean[k] as f64 + (log_std[k] as f64).exp() * noise[k]) as f32)
                    .collect();
                (raw.clone(), box_actions(&raw, act))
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
            PolicyOutput::Gaussian { mean, .. }
            | PolicyOutput::StateDependentGaussian { mean, .. } => {
                let [_, act] = mean.dims();
                box_actions(&to_f32s(mean.clone()), act)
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
            PolicyOutput::StateDependentGaussian { log_std, .. } => log_std
                .clone()
                .add_scalar(0.5 + HALF_LN_2PI)
                .sum_dim(1)
                .mean(),
            PolicyOutput::Categorical { logits } => categorical_entropy(logits.clone()).mean(),
        }
    }
}

/// Rows of `act` values as Box actions.
fn box_actions(rows: &[f32], act: usize) -> Vec<Action> {
    rows.chunks(act)
        .map(|a| Action::Box(a.iter().map(|x| *x as f64).collect()))
        .collect()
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

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;
    use rand::SeedableRng;

    /// A log-std per row that repeats one row is the state-independent Gaussian: the same
    /// log-densities, entropy, mode and samples.
    #[test]
    fn a_state_dependent_gaussian_with_equal_rows_is_the_plain_one() {
        let d = Device::flex();
        let t2 = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [3, 2]), &d);
        let mean = t2(vec![0.0, 1.0, -0.5, 2.0, 0.3, -1.2]);
        let row = vec![-0.5f32, 0.3];
        let plain = PolicyOutput::Gaussian {
            mean: mean.clone(),
            log_std: Tensor::<1>::from_data(TensorData::new(row.clone(), [2]), &d),
        };
        let per_row = PolicyOutput::StateDependentGaussian {
            mean,
            log_std: t2(row.repeat(3)),
        };
        let actions = t2(vec![0.2, 0.0, 1.0, 2.5, -0.1, 0.4]);
        let close = |a: Vec<f32>, b: Vec<f32>| {
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        };
        close(
            to_f32s(plain.log_prob(actions.clone())),
            to_f32s(per_row.log_prob(actions)),
        );
        close(
            to_f32s(plain.mean_entropy()),
            to_f32s(per_row.mean_entropy()),
        );
        assert_eq!(plain.mode(), per_row.mode());
        let rng = || rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let ((a, _), (b, _)) = (plain.sample(&mut rng()), per_row.sample(&mut rng()));
        close(a, b);
    }
}
