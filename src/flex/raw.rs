//! Flex primitives of tensors and their `f32` values, for the code that works on flex's `f32` buffers directly (the
//! tanh kernel, the fused layer, the critic's own gradient, the one-pass Adam).

use std::borrow::Cow;

use burn::backend::flex::FlexTensor;
use burn::backend::{DispatchKindConversion, DispatchTensor, Flex};
use burn::tensor::{Tensor, TensorData};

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

/// A flex tensor of `values` in row-major `dims`.
pub(crate) fn tensor(values: Vec<f32>, dims: &[usize]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, dims.to_vec()))
}

/// The values of `t`, row-major.
pub(crate) fn values(t: &FlexTensor) -> Cow<'_, [f32]> {
    let layout = t.layout();
    let n = layout.num_elements();
    if layout.is_contiguous() {
        let start = layout.start_offset();
        Cow::Borrowed(&t.storage::<f32>()[start..start + n])
    } else {
        Cow::Owned(
            t.clone()
                .into_data()
                .try_to_vec::<f32>()
                .expect("f32 values"),
        )
    }
}
