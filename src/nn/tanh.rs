//! A tanh for Burn's flex backend that avoids its slow scalar `tanh`.
//!
//! Flex computes `tanh` element by element through scalar libm (about 2.1 ms for a
//! `[2048, 64]` tensor on the reference machine), which dominates a full-batch step of a tanh
//! MLP. `tanh(x) = 1 - 2 / (exp(2x) + 1)` costs one `exp` (flex's is about 5x faster than its
//! `tanh`) and four vectorised arithmetic passes: about 0.4 ms (`cargo bench --bench
//! elementwise`). The result is within 2.5e-7 of libm's `tanhf` everywhere (absolute error;
//! exp overflow gives exactly +-1), and autodiff is given the derivative `1 - y^2` of the
//! computed output directly, so the backward pass costs one multiply like Burn's own tanh.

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
    if !x.is_require_grad() {
        return tanh_from_exp(x);
    }
    let x_const = x.clone().detach();
    let y = tanh_from_exp(x_const.clone());
    let slope = (y.clone() * y.clone()).neg().add_scalar(1.0);
    // The value is y (x - x_const is exactly 0); the derivative with respect to x is 1 - y^2.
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
