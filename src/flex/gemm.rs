//! Matrix products of `f32` flex tensors written straight into a fresh buffer.
//!
//! Flex's matmul allocates its output zeroed, as bytes, which Burn's `Bytes` then copies into
//! an `f32`-aligned allocation; at the `[2048, 64]` products of a full-batch step the memset
//! and the copy cost about as much as a tanh pass. `matmul` makes the very `gemm` call flex
//! makes (the same shapes, strides, flags and threading rule, so the same bits) into an
//! uninitialised `Vec<f32>`. `linear_x_backward` and `linear_weight_backward` are Burn's
//! linear backward steps on it (`g W^T` and `x^T g`, the transposes as strided views), for the
//! layers of [`super::dense`] and [`super::backprop`]; the tests there compare every gradient
//! with autodiff's, bit for bit.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::backend::ops::FloatTensorOps;
use burn::tensor::{DType, TensorData};

/// Threshold of `m n k` from which flex lets `gemm` use the thread pool (flex's rule).
const PARALLEL_THRESHOLD: usize = 192 * 192 * 192;

/// `lhs @ rhs` for `lhs: [m, k]` and `rhs: [k, n]` (any strides), row-major `[m, n]`.
///
/// # Panics
/// If either is not a 2-D `f32` tensor or the inner dimensions differ.
pub(super) fn matmul_values(lhs: &FlexTensor, rhs: &FlexTensor) -> Vec<f32> {
    assert!(lhs.dtype() == DType::F32 && rhs.dtype() == DType::F32);
    let (ll, rl) = (lhs.layout(), rhs.layout());
    assert!(ll.shape().num_dims() == 2 && rl.shape().num_dims() == 2);
    let (m, k, n) = (ll.shape()[0], ll.shape()[1], rl.shape()[1]);
    assert_eq!(k, rl.shape()[0], "matmul: inner dimensions differ");
    let (l_rs, l_cs) = (ll.strides()[0], ll.strides()[1]);
    let (r_rs, r_cs) = (rl.strides()[0], rl.strides()[1]);
    let l_data: &[f32] = lhs.storage();
    let r_data: &[f32] = rhs.storage();
    let mut out = Vec::<f32>::with_capacity(m * n);
    let parallelism = if m.saturating_mul(n).saturating_mul(k) >= PARALLEL_THRESHOLD {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the pointers and strides describe `lhs` ([m, k]) and `rhs` ([k, n]) within
    // their buffers, as flex's own matmul passes them; `out` has room for the [m, n] result,
    // which gemm writes in full without reading it (`read_dst` false).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            false,
            l_data.as_ptr().add(ll.start_offset()),
            l_cs,
            l_rs,
            r_data.as_ptr().add(rl.start_offset()),
            r_cs,
            r_rs,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
        out.set_len(m * n);
    }
    out
}

/// `lhs @ rhs` as a tensor: see [`matmul_values`].
pub(super) fn matmul(lhs: &FlexTensor, rhs: &FlexTensor) -> FlexTensor {
    let m = lhs.layout().shape()[0];
    let n = rhs.layout().shape()[1];
    FlexTensor::from_data(TensorData::new(matmul_values(lhs, rhs), [m, n]))
}

/// The input's gradient of `x W` for the output's gradient `grad`: `grad W^T`.
pub(super) fn linear_x_backward(weight: FlexTensor, grad: &FlexTensor) -> FlexTensor {
    matmul(grad, &Flex::float_swap_dims(weight, 0, 1))
}

/// The weight's gradient of `x W` for the output's gradient `grad`: `x^T grad`.
pub(super) fn linear_weight_backward(x: FlexTensor, grad: &FlexTensor) -> FlexTensor {
    matmul(&Flex::float_swap_dims(x, 0, 1), grad)
}
