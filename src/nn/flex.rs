//! Flex primitives of tensors, for the code that works on flex's `f32` buffers directly (the
//! tanh kernel, the fused layer, the critic's own gradient, the one-pass Adam).

use burn::backend::flex::FlexTensor;
use burn::backend::{DispatchKindConversion, DispatchTensor, Flex};
use burn::tensor::Tensor;

/// The flex primitive of a float tensor on a plain (not autodiff) flex device.
///
/// # Panics
/// If the tensor is not one.
pub(crate) fn primitive<const D: usize>(t: Tensor<D>) -> FlexTensor {
    from_dispatch(t.into_dispatch())
}

/// [`primitive`] of a tensor already taken apart by `into_dispatch`.
pub(crate) fn from_dispatch(t: DispatchTensor) -> FlexTensor {
    <DispatchTensor as DispatchKindConversion<Flex>>::try_into_backend(t)
        .expect("a flex float tensor")
        .float()
}
