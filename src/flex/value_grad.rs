//! The critic's loss `mean((V(s) - R)^2)` and its gradient, computed without the autodiff
//! graph on Burn's flex backend.
//!
//! A critic step through autodiff registers every operation in Burn's graph, which costs more
//! than the operations themselves at PPO's minibatches of 64, and Burn keeps its graphs behind
//! one global lock, so an actor and a critic stepping on two threads slow each other down
//! (`cargo bench --bench critic_step` measures both). Here the forward pass
//! keeps what the backward pass needs, and the backward pass calls the very flex operations
//! that Burn's autodiff calls for this loss, in the same order (mean, the square as a product,
//! the difference, the reshape, then the network's layers through [`super::backprop`]), so
//! the loss and every gradient come out bit for bit as from
//! `loss.backward()` (`the_gradient_is_bit_identical_to_autodiffs`). Other backends and dtypes
//! return `None`, and the caller takes the autodiff path.

use burn::backend::Flex;
use burn::backend::ops::FloatTensorOps;
use burn::optim::GradientsParams;
use burn::tensor::{DType, Shape, Tensor};

use super::backprop;
use super::raw::primitive;
use crate::nn::Critic;

#[cfg(test)]
thread_local! {
    /// Gradients this path computed on this thread (tests check that the critic's steps took it).
    pub(crate) static OWN_STEPS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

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
    let (obs, returns) = (obs.clone().inner(), returns.clone().inner());
    let on_flex = crate::device::DeviceSpec::is_flex(&obs.device());
    let dtypes = [obs.dtype(), returns.dtype()];
    if !backprop::applies(&critic.body, &critic.head, &dtypes, on_flex) {
        return None;
    }
    let [batch, _] = obs.dims();
    let returns = primitive(returns);
    let forward = backprop::forward(&critic.body, &critic.head, primitive(obs));
    let v = Flex::float_reshape(forward.out.clone(), Shape::new([batch]));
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
    let grad = Flex::float_reshape(g_d, Shape::new([batch, 1]));

    let mut grads = GradientsParams::new();
    backprop::backward(&critic.body, &critic.head, forward, grad, &mut grads);
    #[cfg(test)]
    OWN_STEPS.with(|c| c.set(c.get() + 1));
    Some((loss_value, grads))
}

#[cfg(test)]
mod tests {
    use super::backprop::testing::assert_layer_grads_identical;
    use super::*;
    use crate::nn::CriticConfig;
    use burn::tensor::{Device, TensorData};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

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
            assert_layer_grads_identical(&critic.body, &critic.head, &grads, &auto_grads);
        }
    }

    /// Off flex (ndarray here), the caller is sent to autodiff.
    #[cfg(feature = "ndarray")]
    #[test]
    fn other_backends_take_autodiff() {
        let device = super::backprop::testing::ndarray_autodiff();
        let critic = CriticConfig::default().init(3, &mut ChaCha8Rng::seed_from_u64(1), &device);
        let obs = Tensor::<2>::zeros([4, 3], &device);
        let returns = Tensor::<1>::zeros([4], &device);
        assert!(value_loss_and_grads(&critic, &obs, &returns).is_none());
    }
}
