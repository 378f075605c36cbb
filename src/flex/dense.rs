//! A hidden layer, `tanh(x W + b)`, as one autodiff operation on Burn's flex backend.
//!
//! Burn computes the layer as a matrix product into a zeroed buffer (which Burn's `Bytes`
//! copies again when malloc's alignment is below its own), a second pass for the bias, and
//! [`super::tanh::tanh`] as a third node of the autodiff graph. Here the product goes straight
//! into an uninitialised buffer ([`super::gemm`]: the same `gemm` call as flex's, so the same
//! bits), the bias add and the tanh run in one sweep over cache-sized blocks, and the graph
//! gets one node. The backward pass is Burn's own for these operations, in the same order: the
//! gradient times the tanh's slope, then Burn's linear backward (the input's and the weight's
//! products through [`super::gemm`], the bias's sum through flex).
//! So a network computes exactly what it computes with Burn's `Linear` and
//! [`super::tanh::tanh`] (`fused_layers_are_bit_identical_to_linear_then_tanh`), only faster.
//! Other backends, dtypes and shapes take that composition.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::{
    BalancedCheckpointing, CheckpointStrategy, NoCheckpointing,
};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{FloatTensorOps, ModuleOps};
use burn::backend::{
    Autodiff, DispatchAutodiffContext, DispatchKindConversion, DispatchTensor, Flex,
};
use burn::nn::Linear;
use burn::tensor::{DType, GradientCheckpointingStrategy, Tensor, TensorData};

/// `tanh(x W + b)` of a hidden layer.
///
/// # Shapes
/// `x: [batch, d_in]` -> `[batch, d_out]`.
pub fn linear_tanh(layer: &Linear, x: Tensor<2>) -> Tensor<2> {
    let fusable = crate::device::DeviceSpec::is_flex(&x.device())
        && x.dtype() == DType::F32
        && layer.weight.val().dtype() == DType::F32
        && layer.bias.is_some();
    if !fusable {
        return crate::flex::tanh::tanh(layer.forward(x));
    }
    let weight = layer.weight.val();
    // An input without autodiff meets autodiff parameters as a constant, as Burn's ops take
    // it: give it the parameters' autodiff kind.
    let x = match weight.gradient_checkpointing_strategy() {
        Some(strategy) if !x.is_autodiff() => {
            x.autodiff().with_gradient_checkpointing_strategy(strategy)
        }
        _ => x,
    };
    let weight = weight.into_dispatch();
    let bias = layer.bias.as_ref().expect("a bias").val().into_dispatch();
    let x = x.into_dispatch();
    match x.autodiff {
        DispatchAutodiffContext::Disabled => {
            let [x, weight, bias] = [x, weight, bias].map(super::raw::from_dispatch);
            Tensor::from_primitive::<Flex>(forward(&x, &weight, &bias, false).0)
        }
        DispatchAutodiffContext::Enabled(GradientCheckpointingStrategy::Disabled) => {
            tracked::<NoCheckpointing>([x, weight, bias])
        }
        DispatchAutodiffContext::Enabled(GradientCheckpointingStrategy::Balanced) => {
            tracked::<BalancedCheckpointing>([x, weight, bias])
        }
    }
}

#[cfg(test)]
thread_local! {
    /// Forward passes the fused layer took on this thread (tests check that it, not the
    /// composition, ran).
    static FUSED_FORWARDS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// `tanh(x W + b)` and, if `with_slope`, the slopes `1 - tanh^2`.
pub(super) fn forward(
    x: &FlexTensor,
    weight: &FlexTensor,
    bias: &FlexTensor,
    with_slope: bool,
) -> (FlexTensor, Option<FlexTensor>) {
    #[cfg(test)]
    FUSED_FORWARDS.with(|c| c.set(c.get() + 1));
    let (m, n) = (x.layout().shape()[0], weight.layout().shape()[1]);
    let mut z = super::gemm::matmul_values(x, weight);
    let bias_values: Vec<f32>;
    let bias: &[f32] = if bias.layout().is_contiguous() && bias.layout().start_offset() == 0 {
        &bias.storage::<f32>()[..n]
    } else {
        bias_values = bias
            .clone()
            .into_data()
            .try_to_vec::<f32>()
            .expect("an f32 bias");
        &bias_values
    };
    let slope = super::tanh::bias_tanh_in_place(&mut z, bias, with_slope);
    let tensor = |v: Vec<f32>| FlexTensor::from_data(TensorData::new(v, [m, n]));
    (tensor(z), slope.map(tensor))
}

/// The backward step: the gradient times the slope, then Burn's linear backward.
#[derive(Debug)]
struct LinearTanhBackward;

/// What the backward step needs: `x` (for the weight's gradient), `W` (for `x`'s), the slope.
type State = (Option<FlexTensor>, Option<FlexTensor>, FlexTensor);

impl Backward<Flex, 3> for LinearTanhBackward {
    type State = State;

    fn backward(self, ops: Ops<State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let (x, weight, slope) = ops.state;
        let grad = Flex::float_mul(grads.consume::<Flex>(&ops.node), slope);
        if let Some(node) = node_x {
            let weight = weight.expect("the weight, kept for x's gradient");
            grads.register::<Flex>(node.id, super::gemm::linear_x_backward(weight, &grad));
        }
        if let Some(node) = node_weight {
            let x = x.expect("x, kept for the weight's gradient");
            grads.register::<Flex>(node.id, super::gemm::linear_weight_backward(x, &grad));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, Flex::linear_bias_backward(grad));
        }
    }
}

/// The layer on an autodiff device with checkpoint strategy `C`.
fn tracked<C: CheckpointStrategy>(inputs: [DispatchTensor; 3]) -> Tensor<2>
where
    DispatchTensor: DispatchKindConversion<Autodiff<Flex, C>>,
{
    let [x, weight, bias] = inputs.map(|t| {
        <DispatchTensor as DispatchKindConversion<Autodiff<Flex, C>>>::try_into_backend(t)
            .expect("an autodiff flex float tensor")
            .float()
    });
    let (x_tracked, weight_tracked) = (x.is_tracked(), weight.is_tracked());
    let [(x, x_node), (weight, weight_node), (bias, bias_node)] =
        [x, weight, bias].map(|t| t.into_parts());
    let y = match LinearTanhBackward
        .prepare::<C>([x_node, weight_node, bias_node])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let (y, slope) = forward(&x, &weight, &bias, true);
            // As Burn's linear: x only for the weight's gradient, and the weight only for x's.
            let state = (
                weight_tracked.then_some(x),
                x_tracked.then_some(weight),
                slope.expect("slope"),
            );
            prep.finish(state, y)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(&x, &weight, &bias, false).0),
    };
    Tensor::from_primitive::<Autodiff<Flex, C>>(y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::{Module, Param};
    use burn::tensor::Device;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random<const D: usize>(
        rng: &mut ChaCha8Rng,
        shape: [usize; D],
        scale: f32,
        device: &Device,
    ) -> Tensor<D> {
        let n = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-scale..scale)).collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    fn bits<const D: usize>(t: Tensor<D>) -> Vec<u32> {
        crate::tensor::to_f32s(t.flatten::<1>(0, D - 1))
            .iter()
            .map(|x| x.to_bits())
            .collect()
    }

    /// Forward values and the gradients of x, W and b, against Burn's `Linear` followed by
    /// `fast_tanh`, on the autodiff device and off it: every bit the same. The shapes cover a
    /// minibatch, a full batch (where gemm may use the thread pool), a remainder after the
    /// tanh kernel's blocks, an input that needs no gradient (also one without autodiff), and
    /// an empty batch.
    #[test]
    fn fused_layers_are_bit_identical_to_linear_then_tanh() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let device = Device::flex().autodiff();
        for (batch, d_in, d_out, x_tracked) in [
            (64, 17, 64, false),
            (2048, 64, 64, true),
            (37, 5, 3, true),
            (2048, 11, 64, false),
            (0, 4, 3, true),
        ] {
            let layer = Linear {
                weight: Param::from_tensor(random(&mut rng, [d_in, d_out], 3.0, &device)),
                bias: Some(Param::from_tensor(random(&mut rng, [d_out], 1.0, &device))),
            };
            let x = random(&mut rng, [batch, d_in], 2.0, &device);
            let x = if x_tracked { x.require_grad() } else { x };
            let r = random(&mut rng, [batch, d_out], 1.0, &device);
            let before = FUSED_FORWARDS.with(|c| c.get());
            let fused = linear_tanh(&layer, x.clone());
            assert_eq!(
                FUSED_FORWARDS.with(|c| c.get()),
                before + 1,
                "the fused layer ran"
            );
            let plain = crate::flex::tanh::tanh(layer.forward(x.clone()));
            assert_eq!(
                bits(fused.clone()),
                bits(plain.clone()),
                "forward {batch}x{d_in}x{d_out}"
            );
            let g_fused = (fused * r.clone()).sum().backward();
            // An input without autodiff (PPO's minibatches) meets the layer as a constant.
            let g_inner = (!x_tracked).then(|| {
                let y = linear_tanh(&layer, x.clone().inner());
                (y * r.clone()).sum().backward()
            });
            let g_plain = (plain * r).sum().backward();
            let grad =
                |g: &burn::tensor::Gradients, t: &Tensor<2>| bits(t.grad(g).expect("a gradient"));
            let w = layer.weight.val();
            assert_eq!(grad(&g_fused, &w), grad(&g_plain, &w), "weight gradient");
            let b = layer.bias.as_ref().unwrap().val();
            assert_eq!(
                bits(b.grad(&g_fused).unwrap()),
                bits(b.grad(&g_plain).unwrap()),
                "bias gradient"
            );
            if x_tracked {
                assert_eq!(grad(&g_fused, &x), grad(&g_plain, &x), "input gradient");
            } else {
                assert!(x.grad(&g_fused).is_none());
                let g_inner = g_inner.expect("an input without autodiff");
                assert_eq!(
                    grad(&g_inner, &w),
                    grad(&g_plain, &w),
                    "weight, constant input"
                );
            }
            // Off the autodiff device (a policy acting, evaluation).
            let valid = layer.valid();
            let x = x.inner();
            let before = FUSED_FORWARDS.with(|c| c.get());
            let fused = linear_tanh(&valid, x.clone());
            assert_eq!(
                FUSED_FORWARDS.with(|c| c.get()),
                before + 1,
                "the fused layer ran"
            );
            assert_eq!(
                bits(fused),
                bits(crate::flex::tanh::tanh(valid.forward(x))),
                "forward without autodiff"
            );
        }
    }
}
