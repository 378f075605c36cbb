//! A tanh for Burn's flex backend that avoids its slow scalar `tanh`.
//!
//! Flex computes `tanh` element by element through scalar libm (about 2.1 ms for a
//! `[2048, 64]` tensor on the reference machine), which dominates a full-batch step of a tanh
//! MLP. `tanh(x) = 1 - 2 / (exp(2x) + 1)` costs one `exp` (flex's is about 5x faster than its
//! `tanh`) and four vectorised arithmetic passes: about 0.4 ms (`cargo bench --bench
//! elementwise`). The result is within 2.5e-7 of libm's `tanhf` everywhere (absolute error;
//! exp overflow gives exactly +-1), and autodiff is given the derivative `1 - y^2` of the
//! computed output directly, so the backward pass costs one multiply like Burn's own tanh.
//!
//! The derivative must not come from differentiating the `exp` formula: `d/dx exp(2x)` is
//! `inf` once `x` passes about 44 (f32 overflow), and `0 * inf` makes the gradient NaN. So
//! whenever `x` takes part in an autodiff graph ([`Tensor::is_tracked`], true for a layer's
//! pre-activation, not only for leaf tensors), the value is computed on a detached copy and
//! the slope is attached by hand.

use burn::tensor::Tensor;

/// `tanh(x)` from `exp`, without gradient tracking.
fn tanh_from_exp<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    x.mul_scalar(2.0)
        .exp()
        .add_scalar(1.0)
        .recip()
        .mul_scalar(-2.0)
        .add_scalar(1.0)
}

/// Hyperbolic tangent, elementwise, differentiable.
///
/// # Shapes
/// Any; the output has the input's shape.
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    // The exp formula only pays on flex, whose own tanh is scalar libm; GPU backends and
    // ndarray have a fast tanh with its exact derivative built in.
    if !crate::device::Backend::is_flex(&x.device()) {
        return x.tanh();
    }
    if !x.is_tracked() {
        return tanh_from_exp(x);
    }
    // Value and slope on the inner backend: no graph bookkeeping for these passes.
    let y = tanh_from_exp(x.clone().without_autodiff());
    let slope = (y.clone() * y.clone()).neg().add_scalar(1.0);
    let (y, slope) = (y.autodiff(), slope.autodiff());
    let x_const = x.clone().detach();
    // The value is exactly y (x - x_const is exactly 0); the derivative with respect to x is
    // 1 - y^2, which is 0, not NaN, where exp overflowed.
    y + (x - x_const) * slope
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    #[test]
    fn matches_libm_tanh_within_float_precision() {
        let xs: Vec<f32> = (-2000..=2000)
            .map(|i| i as f32 * 0.006)
            .chain([-100.0, 100.0, 1e-6, -1e-7, 0.0])
            .collect();
        let n = xs.len();
        let t = Tensor::<1>::from_data(TensorData::new(xs.clone(), [n]), &Device::flex());
        let ys = crate::tensor::to_f32s(tanh(t));
        for (x, y) in xs.iter().zip(ys) {
            assert!(
                (y - x.tanh()).abs() <= 2.5e-7,
                "tanh({x}) = {y}, libm {}",
                x.tanh()
            );
        }
    }

    /// The path the networks take: tanh of a layer's pre-activation (not a leaf tensor), with
    /// pre-activations far beyond exp's f32 range.
    #[test]
    fn gradient_through_a_network_is_finite_and_exact_at_large_pre_activations() {
        use burn::module::Param;
        use burn::nn::Linear;
        let device = Device::flex().autodiff();
        // One input, five units: pre-activations w * 1 + b = -60, -45, 0.3, 45, 60.
        let w = [-60.0f32, -45.0, 0.3, 45.0, 60.0];
        let layer = Linear {
            weight: Param::from_tensor(Tensor::<2>::from_data(
                TensorData::new(w.to_vec(), [1, 5]),
                &device,
            )),
            bias: Some(Param::from_tensor(Tensor::<1>::zeros([5], &device))),
        };
        let x = Tensor::<2>::from_data(TensorData::new(vec![1.0f32], [1, 1]), &device);
        let pre = layer.forward(x);
        assert!(pre.is_tracked() && !pre.is_require_grad());
        let grads = tanh(pre).sum().backward();
        let g = crate::tensor::to_f32s(layer.weight.val().grad(&grads).expect("gradient"));
        for (w, g) in w.iter().zip(g) {
            let want = 1.0 - w.tanh().powi(2);
            assert!(g.is_finite(), "d tanh({w}) is {g}");
            assert!((g - want).abs() < 1e-6, "d tanh({w}) = {g}, want {want}");
        }
    }

    #[test]
    fn gradient_is_one_minus_tanh_squared() {
        let device = Device::flex().autodiff();
        let xs = vec![-3.0f32, -0.5, 0.0, 0.25, 2.0];
        let x = Tensor::<1>::from_data(TensorData::new(xs.clone(), [5]), &device).require_grad();
        let grads = tanh(x.clone()).sum().backward();
        let g = crate::tensor::to_f32s(x.grad(&grads).expect("gradient"));
        for (x, g) in xs.iter().zip(g) {
            let want = 1.0 - x.tanh().powi(2);
            assert!((g - want).abs() < 1e-6, "d tanh({x}) = {g}, want {want}");
        }
    }
}
