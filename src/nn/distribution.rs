//! Log-probabilities and entropies of the policy's distributions, as tensor expressions
//! that autodiff can differentiate.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor};

const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// Log-density of `actions` under a diagonal Gaussian, summed over action dimensions.
///
/// # Shapes
/// `mean: [batch, act]`, `log_std: [act]`, `actions: [batch, act]` -> `[batch]`.
pub fn gaussian_log_prob(mean: Tensor<2>, log_std: Tensor<1>, actions: Tensor<2>) -> Tensor<1> {
    let [batch, act] = mean.dims();
    let log_std = log_std.reshape([1, act]);
    let z = (actions - mean) / log_std.clone().exp();
    let per_dim = z.powi_scalar(2).mul_scalar(-0.5) - log_std - HALF_LN_2PI;
    per_dim.sum_dim(1).reshape([batch])
}

/// Entropy of a diagonal Gaussian with state-independent `log_std`: `sum(0.5 + 0.5 ln 2pi + log_std)`.
///
/// # Shapes
/// `log_std: [act]` -> `[1]`.
pub fn gaussian_entropy(log_std: Tensor<1>) -> Tensor<1> {
    log_std.add_scalar(0.5 + HALF_LN_2PI).sum()
}

/// Log-probability of the chosen `actions` under a categorical distribution with `logits`.
///
/// # Shapes
/// `logits: [batch, n]`, `actions: [batch]` (indices) -> `[batch]`.
pub fn categorical_log_prob(logits: Tensor<2>, actions: Tensor<1, Int>) -> Tensor<1> {
    let [batch, _] = logits.dims();
    log_softmax(logits, 1)
        .gather(1, actions.reshape([batch, 1]))
        .reshape([batch])
}

/// Entropy of categorical distributions with `logits`.
///
/// # Shapes
/// `logits: [batch, n]` -> `[batch]`.
pub fn categorical_entropy(logits: Tensor<2>) -> Tensor<1> {
    let [batch, _] = logits.dims();
    let log_p = log_softmax(logits, 1);
    (log_p.clone().exp() * log_p)
        .sum_dim(1)
        .neg()
        .reshape([batch])
}
