//! The forward and backward pass of an MLP body with a linear head on Burn's flex backend,
//! without the autodiff graph: what [`super::value_grad::value_loss_and_grads`],
//! [`super::policy_grad::clipped_surrogate_and_grads`] and [`super::policy_grad::vanilla_pg_and_grads`] share.
//!
//! The forward pass keeps what the backward pass needs. The backward pass calls the flex
//! operations Burn's autodiff calls for these layers, in the same order (the head's bias,
//! weight and input gradients, then each hidden layer's slope and linear backward, as
//! [`super::dense`]'s fused layer defines them), so every gradient comes out bit for bit as
//! from `loss.backward()`.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{FloatTensorOps, ModuleOps};
use burn::module::{Param, ParamId};
use burn::nn::Linear;
use burn::optim::GradientsParams;
use burn::tensor::{DType, Tensor};

use super::gemm;
use super::raw::primitive;
use crate::nn::Mlp;

/// Whether this path applies to a network of `body` and `head` fed with `inputs`: all on a
/// flex device, all `f32`, every layer with a bias.
pub(super) fn applies(body: &Mlp, head: &Linear, inputs: &[DType], on_flex: bool) -> bool {
    on_flex
        && inputs.iter().all(|d| *d == DType::F32)
        && head.weight.val().dtype() == DType::F32
        && head.bias.is_some()
        && body.layers.iter().all(|l| l.bias.is_some())
}

/// A forward pass through `body` and `head`, with what its backward pass needs.
pub(super) struct Forward {
    /// The head's output, `[batch, d_out]`.
    pub out: FlexTensor,
    /// Each hidden layer's input.
    inputs: Vec<FlexTensor>,
    /// Each hidden layer's slope `1 - tanh^2`.
    slopes: Vec<FlexTensor>,
    /// The last hidden layer's output (the head's input).
    last: FlexTensor,
}

/// The forward pass of `x` (`[batch, d_in]`) through `body` and `head`; [`applies`] must hold.
pub(super) fn forward(body: &Mlp, head: &Linear, x: FlexTensor) -> Forward {
    let mut inputs = Vec::with_capacity(body.layers.len());
    let mut slopes = Vec::with_capacity(body.layers.len());
    let mut h = x;
    for layer in &body.layers {
        let (y, slope) = super::dense::forward(&h, &param(&layer.weight), &bias(layer), true);
        inputs.push(h);
        slopes.push(slope.expect("a slope"));
        h = y;
    }
    let out = Flex::linear(h.clone(), param(&head.weight), Some(bias(head)));
    Forward {
        out,
        inputs,
        slopes,
        last: h,
    }
}

/// The backward pass of `forward` for the gradient `grad` of its output: registers the
/// gradient of every weight and bias of `body` and `head` in `grads`. The input gets none.
pub(super) fn backward(
    body: &Mlp,
    head: &Linear,
    forward: Forward,
    grad: FlexTensor,
    grads: &mut GradientsParams,
) {
    let Forward {
        mut inputs,
        mut slopes,
        last,
        ..
    } = forward;
    let head_bias_grad = Flex::linear_bias_backward(grad.clone());
    let head_weight_grad = gemm::linear_weight_backward(last, &grad);
    let mut grad = gemm::linear_x_backward(param(&head.weight), &grad);
    register::<2>(grads, head.weight.id, head_weight_grad);
    register::<1>(grads, bias_id(head), head_bias_grad);
    for (i, layer) in body.layers.iter().enumerate().rev() {
        let g_z = Flex::float_mul(grad, slopes.pop().expect("a slope"));
        let x = inputs.pop().expect("an input");
        grad = if i > 0 {
            gemm::linear_x_backward(param(&layer.weight), &g_z)
        } else {
            // The input needs no gradient.
            g_z.clone()
        };
        let weight_grad = gemm::linear_weight_backward(x, &g_z);
        register::<2>(grads, layer.weight.id, weight_grad);
        register::<1>(grads, bias_id(layer), Flex::linear_bias_backward(g_z));
    }
}

/// A parameter's value, as a flex primitive.
pub(super) fn param<const D: usize>(p: &Param<Tensor<D>>) -> FlexTensor {
    primitive(p.val().inner())
}

fn bias(layer: &Linear) -> FlexTensor {
    param(layer.bias.as_ref().expect("a bias"))
}

fn bias_id(layer: &Linear) -> ParamId {
    layer.bias.as_ref().expect("a bias").id
}

/// `grad` (of rank `D`, the parameter's) as the gradient of parameter `id`.
pub(super) fn register<const D: usize>(grads: &mut GradientsParams, id: ParamId, grad: FlexTensor) {
    grads.register::<D>(id, Tensor::from_primitive::<Flex>(grad));
}

/// What the bit-identity tests of the own-gradient paths share.
#[cfg(test)]
pub(super) mod testing {
    use super::*;

    /// The bits of every value of `t`.
    pub fn bits<const D: usize>(t: Tensor<D>) -> Vec<u32> {
        let n = t.shape().num_elements();
        crate::tensor::to_f32s(t.reshape([n]))
            .iter()
            .map(|x| x.to_bits())
            .collect()
    }

    /// An autodiff device of another backend (ndarray), where the own-gradient paths return
    /// `None`.
    #[cfg(feature = "ndarray")]
    pub fn ndarray_autodiff() -> burn::tensor::Device {
        crate::device::DeviceSpec::parse("ndarray")
            .unwrap()
            .device()
            .unwrap()
            .autodiff()
    }

    /// Asserts that `own` and `auto` hold the same bits for every weight and bias of `body`
    /// and `head`.
    pub fn assert_layer_grads_identical(
        body: &Mlp,
        head: &Linear,
        own: &GradientsParams,
        auto: &GradientsParams,
    ) {
        for layer in body.layers.iter().chain([head]) {
            let w = layer.weight.id;
            assert_eq!(
                bits(own.get::<2>(w).unwrap()),
                bits(auto.get::<2>(w).unwrap())
            );
            let b = bias_id(layer);
            assert_eq!(
                bits(own.get::<1>(b).unwrap()),
                bits(auto.get::<1>(b).unwrap())
            );
        }
    }
}
