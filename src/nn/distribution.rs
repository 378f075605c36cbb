//! Log-probabilities and entropies of the policy's distributions, as tensor expressions
//! that autodiff can differentiate.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor};

pub(crate) const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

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

/// Log-density of `actions` under diagonal Gaussians with a log-std per observation, summed
/// over action dimensions.
///
/// # Shapes
/// `mean`, `log_std`, `actions: [batch, act]` -> `[batch]`.
pub fn state_dependent_gaussian_log_prob(
    mean: Tensor<2>,
    log_std: Tensor<2>,
    actions: Tensor<2>,
) -> Tensor<1> {
    let [batch, _] = mean.dims();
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

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    use crate::tensor::to_f32s;

    #[test]
    fn gaussian_log_prob_and_entropy_match_the_closed_form() {
        let d = Device::flex();
        let mean =
            Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 1.0, -0.5, 2.0], [2, 2]), &d);
        let log_std = Tensor::<1>::from_data(TensorData::new(vec![-0.5f32, 0.3], [2]), &d);
        let a = Tensor::<2>::from_data(TensorData::new(vec![0.2f32, 0.0, 1.0, 2.5], [2, 2]), &d);
        let got = to_f32s(gaussian_log_prob(mean, log_std.clone(), a));
        let (m, ls, a) = ([0.0, 1.0, -0.5, 2.0], [-0.5f64, 0.3], [0.2, 0.0, 1.0, 2.5]);
        for row in 0..2 {
            let want: f64 = (0..2)
                .map(|j| {
                    let s = ls[j].exp();
                    let z = (a[row * 2 + j] - m[row * 2 + j]) / s;
                    -0.5 * z * z - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
                })
                .sum();
            assert!(
                (got[row] as f64 - want).abs() < 1e-5,
                "row {row}: {} vs {want}",
                got[row]
            );
        }
        let h = to_f32s(gaussian_entropy(log_std))[0] as f64;
        let want: f64 = ls
            .iter()
            .map(|l| 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + l)
            .sum();
        assert!((h - want).abs() < 1e-5);
    }

    #[test]
    fn categorical_log_prob_and_entropy_match_the_softmax() {
        let d = Device::flex();
        let logits = Tensor::<2>::from_data(
            TensorData::new(vec![1.0f32, 2.0, 0.5, -1.0, 0.0, 3.0], [2, 3]),
            &d,
        );
        let actions = Tensor::<1, Int>::from_data(TensorData::new(vec![1i64, 2], [2]), &d);
        let lp = to_f32s(categorical_log_prob(logits.clone(), actions));
        let h = to_f32s(categorical_entropy(logits));
        for (row, (l, a)) in [([1.0f64, 2.0, 0.5], 1), ([-1.0, 0.0, 3.0], 2)]
            .iter()
            .enumerate()
        {
            let z: f64 = l.iter().map(|x| x.exp()).sum();
            let p: Vec<f64> = l.iter().map(|x| x.exp() / z).collect();
            assert!((lp[row] as f64 - p[*a].ln()).abs() < 1e-5);
            let want: f64 = -p.iter().map(|q| q * q.ln()).sum::<f64>();
            assert!((h[row] as f64 - want).abs() < 1e-5);
        }
    }
}
