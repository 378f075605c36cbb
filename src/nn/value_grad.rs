//! The critic's loss `mean((V(s) - R)^2)` and its gradient, computed without the autodiff
//! graph on Burn's flex backend.
//!
//! A critic step through autodiff registers every operation in Burn's graph, which costs more
//! than the operations themselves at PPO's minibatches of 64, and Burn keeps its graphs behind
//! one global lock, so an actor and a critic stepping on two threads slow each other down
//! (`cargo bench --bench critic_step` measures both). Here the forward pass
//! keeps what the backward pass needs, and the backward pass calls the very flex operations
//! that Burn's autodiff calls for this loss, in the same order (mean, the square as a product,
//! the difference, the reshape, the output layer's linear backward, then each hidden layer's
//! slope and linear backward), so the loss and every gradient come out bit for bit as from
//! `loss.backward()` (`the_gradient_is_bit_identical_to_autodiffs`). Other backends and dtypes
//! return `None`, and the caller takes the autodiff path.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{FloatTensorOps, ModuleOps};
use burn::module::{Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{DType, Shape, Tensor};

use super::Critic;
use super::flex::primitive;

/// The value loss of `critic` on `obs` against `returns`, and its gradient with respect to the
/// critic's parameters; `None` where this path does not apply (see the module's doc).
///
/// # Shapes
/// `obs: [batch, obs_dim]`, `returns: [batch]` (tensors of either device kind).
pub fn value_loss_and_grads(
    critic: &Critic,
    obs: &Tensor<2>,
    returns: &Tensor<1>,
) -> Option<(f64, GradientsParams)> {
    let head_bias = critic.head.bias.as_ref()?;
    let (obs, returns) = (obs.clone().inner(), returns.clone().inner());
    let f32s = obs.dtype() == DType::F32
        && returns.dtype() == DType::F32
        && critic.head.weight.val().dtype() == DType::F32;
    if !crate::device::Backend::is_flex(&obs.device())
        || !f32s
        || critic.body.layers.iter().any(|l| l.bias.is_none())
    {
        return None;
    }
    let [batch, _] = obs.dims();
    let x = primitive(obs);
    let returns = primitive(returns);

    // Forward, keeping each hidden layer's input and slope.
    let mut inputs = Vec::with_capacity(critic.body.layers.len());
    let mut slopes = Vec::with_capacity(critic.body.layers.len());
    let mut h = x;
    for layer in &critic.body.layers {
        let weight = param(&layer.weight);
        let bias = param(layer.bias.as_ref().expect("a bias"));
        let (y, slope) = super::dense::forward(&h, &weight, &bias, true);
        inputs.push(h);
        slopes.push(slope.expect("slope"));
        h = y;
    }
    let head_weight = param(&critic.head.weight);
    let v = Flex::linear(h.clone(), head_weight.clone(), Some(param(head_bias)));
    let v = Flex::float_reshape(v, Shape::new([batch]));
    let d = Flex::float_sub(v, returns);
    let square = Flex::float_mul(d.clone(), d.clone());
    let loss = Flex::float_mean(square);
    let loss_value = f64::from(loss.storage::<f32>()[0]);

    // Backward, as autodiff: the mean's gradient `ones * (1 / n)` times the seed 1; the
    // square `d * d` sends `g d` to each factor, summed; the difference and the reshape pass
    // the gradient on.
    let seed = Flex::float_ones(Shape::new([1]), &Default::default(), DType::F32.into());
    let mean_grad = Flex::float_mul_scalar(
        Flex::float_ones(Shape::new([batch]), &Default::default(), DType::F32.into()),
        (1_f64 / batch as f64).into(),
    );
    let g_square = Flex::float_mul(mean_grad, seed);
    let g_lhs = Flex::float_mul(g_square.clone(), d.clone());
    let g_rhs = Flex::float_mul(g_square, d);
    let g_d = Flex::float_add(g_rhs, g_lhs);
    let mut grad = Flex::float_reshape(g_d, Shape::new([batch, 1]));

    let mut grads = GradientsParams::new();
    let head_bias_grad = Flex::linear_bias_backward(grad.clone());
    let head_weight_grad = Flex::linear_weight_backward(h, grad.clone());
    grad = Flex::linear_x_backward(head_weight, grad);
    register::<2>(&mut grads, critic.head.weight.id, head_weight_grad);
    register::<1>(&mut grads, head_bias.id, head_bias_grad);
    for (i, layer) in critic.body.layers.iter().enumerate().rev() {
        let g_z = Flex::float_mul(grad, slopes.pop().expect("a slope"));
        let x = inputs.pop().expect("an input");
        if i > 0 {
            let weight = param(&layer.weight);
            grad = Flex::linear_x_backward(weight, g_z.clone());
        } else {
            // The observations need no gradient.
            grad = g_z.clone();
        }
        let weight_grad = Flex::linear_weight_backward(x, g_z.clone());
        register::<2>(&mut grads, layer.weight.id, weight_grad);
        let bias = layer.bias.as_ref().expect("a bias");
        register::<1>(&mut grads, bias.id, Flex::linear_bias_backward(g_z));
    }
    Some((loss_value, grads))
}

/// A parameter's value, as a flex primitive.
fn param<const D: usize>(p: &Param<Tensor<D>>) -> FlexTensor {
    primitive(p.val().inner())
}

/// `grad` (of rank `D`, the parameter's) as the gradient of parameter `id`.
fn register<const D: usize>(grads: &mut GradientsParams, id: ParamId, grad: FlexTensor) {
    grads.register::<D>(id, Tensor::from_primitive::<Flex>(grad));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::CriticConfig;
    use burn::tensor::{Device, TensorData};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn bits<const D: usize>(t: Tensor<D>) -> Vec<u32> {
        let n = t.shape().num_elements();
        crate::tensor::to_f32s(t.reshape([n]))
            .iter()
            .map(|x| x.to_bits())
            .collect()
    }

    /// The loss and every parameter's gradient against `loss.backward()`, bit for bit: full
    /// batches and minibatches, one, two or three hidden layers, large returns.
    #[test]
    fn the_gradient_is_bit_identical_to_autodiffs() {
        let device = Device::flex().autodiff();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (batch, obs_dim, hidden) in [
            (2048, 17, vec![64, 64]),
            (64, 11, vec![64, 64]),
            (37, 3, vec![16]),
            (100, 5, vec![8, 12, 4]),
        ] {
            let critic = CriticConfig { hidden }.init(obs_dim, &mut rng, &device);
            let mut uniform = |n: usize, s: f32| -> Vec<f32> {
                (0..n).map(|_| rng.random_range(-s..s)).collect()
            };
            let obs = Tensor::<2>::from_data(
                TensorData::new(uniform(batch * obs_dim, 3.0), [batch, obs_dim]),
                &device,
            );
            let returns =
                Tensor::<1>::from_data(TensorData::new(uniform(batch, 50.0), [batch]), &device);
            let (loss, grads) = value_loss_and_grads(&critic, &obs, &returns).expect("flex f32");
            let auto = crate::algo::Agent::new(
                crate::nn::ActorConfig::default().init(
                    obs_dim,
                    &critic_envs::Space::Discrete(2),
                    &mut ChaCha8Rng::seed_from_u64(0),
                    &device,
                ),
                critic.clone(),
                1e-3,
                1e-3,
                1e-8,
                1.0,
            )
            .value_loss(obs, returns);
            let auto_grads = GradientsParams::from_grads(auto.backward(), &critic);
            assert_eq!(
                (loss as f32).to_bits(),
                crate::tensor::to_f32s(auto.clone())[0].to_bits()
            );
            for layer in critic.body.layers.iter().chain([&critic.head]) {
                let w = layer.weight.id;
                assert_eq!(
                    bits(grads.get::<2>(w).unwrap()),
                    bits(auto_grads.get::<2>(w).unwrap())
                );
                let b = layer.bias.as_ref().unwrap().id;
                assert_eq!(
                    bits(grads.get::<1>(b).unwrap()),
                    bits(auto_grads.get::<1>(b).unwrap())
                );
            }
        }
    }

    /// Off flex (ndarray here), the caller is sent to autodiff.
    #[cfg(feature = "ndarray")]
    #[test]
    fn other_backends_take_autodiff() {
        let device = crate::device::Backend::parse("ndarray")
            .unwrap()
            .device()
            .unwrap()
            .autodiff();
        let critic = CriticConfig::default().init(3, &mut ChaCha8Rng::seed_from_u64(1), &device);
        let obs = Tensor::<2>::zeros([4, 3], &device);
        let returns = Tensor::<1>::zeros([4], &device);
        assert!(value_loss_and_grads(&critic, &obs, &returns).is_none());
    }
}
