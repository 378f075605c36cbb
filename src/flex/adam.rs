//! Adam in one pass over each parameter's buffer on Burn's flex backend.
//!
//! Burn's `Adam` takes a step as thirteen tensor operations per parameter (moment updates, bias
//! correction, square root, division, learning rate, subtraction), each a pass over memory and
//! an allocation. For the small tensors of these networks (a `[64, 64]` weight is 4096 values)
//! the per-operation cost dominates: in a PPO update, which takes 640 Adam steps on minibatches
//! of 64, Burn's Adam was about a third of the update's time.
//!
//! [`FusedAdam`] computes the same step in one loop over the raw `f32` buffers of the
//! parameter, its gradient and both moments, with **the same `f32` operations in the same
//! order** as Burn's `Adam` (`m <- m b1 + g (1 - b1)`, `v <- v b2 + g^2 (1 - b2)`,
//! `p <- p - lr (m c) / (sqrt(v) + eps s)` with Burn's bias-correction factors), so every
//! parameter and moment comes out bit for bit as with Burn's `Adam`
//! (`fused_steps_are_bit_identical_to_burns_adam`). Its state is Burn's `AdamState`, so
//! checkpoints are unchanged. Other backends and dtypes, and any non-contiguous buffer, take
//! Burn's `Adam`.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::optim::{
    Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::tensor::{DType, Device, Tensor, TensorData};

use super::raw::primitive;

#[cfg(test)]
thread_local! {
    /// Steps the one-pass loop took on this thread (tests check that it, not the fallback, ran).
    static FUSED_STEPS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Adam's first-moment decay (PyTorch's and Burn's default, the paper's).
const BETA_1: f32 = 0.9;
/// Adam's second-moment decay.
const BETA_2: f32 = 0.999;

/// A module optimizer taking [`FusedAdam`] steps with betas 0.9 and 0.999 and this epsilon.
pub fn adam(epsilon: f64) -> ModuleOptimizer {
    ModuleOptimizer::from(FusedAdam::new(epsilon as f32))
}

/// Adam (no weight decay, no AMSGrad) whose flex `f32` steps are one loop per parameter.
#[derive(Clone)]
pub struct FusedAdam {
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    /// Burn's Adam with the same settings, for what the loop does not cover.
    burn: Adam,
}

impl FusedAdam {
    /// Betas 0.9 and 0.999 and the given epsilon.
    pub fn new(epsilon: f32) -> Self {
        Self::with_betas(BETA_1, BETA_2, epsilon)
    }

    /// The given betas and epsilon.
    pub fn with_betas(beta_1: f32, beta_2: f32, epsilon: f32) -> Self {
        let burn = AdamConfig::new()
            .with_beta_1(beta_1)
            .with_beta_2(beta_2)
            .with_epsilon(epsilon)
            .build();
        Self {
            beta_1,
            beta_2,
            epsilon,
            burn,
        }
    }
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let fusable = |t: &Tensor<D>| {
            crate::device::DeviceSpec::is_flex(&t.device()) && t.dtype() == DType::F32
        };
        let state_fusable = state.as_ref().is_none_or(|s| {
            let m = &s.momentum;
            m.max_moment_2.is_none() && fusable(&m.moment_1) && fusable(&m.moment_2)
        });
        if !(fusable(&tensor) && fusable(&grad) && state_fusable) {
            return self.burn.step(lr, tensor, grad, state);
        }
        let shape = tensor.shape();
        let (param, grad) = (primitive(tensor), primitive(grad));
        let moments = state.map(|s| {
            (
                s.momentum.time,
                primitive(s.momentum.moment_1),
                primitive(s.momentum.moment_2),
            )
        });
        if !contiguous(&grad)
            || !contiguous(&param)
            || moments
                .as_ref()
                .is_some_and(|(_, m, v)| !contiguous(m) || !contiguous(v))
        {
            // Rare (a strided view); put the tensors back and let Burn's Adam take the step.
            let state = moments.map(|(time, m, v)| {
                AdamState::new(AdaptiveMomentumState::new(time, tensor_of(m), tensor_of(v)))
            });
            return self.burn.step(lr, tensor_of(param), tensor_of(grad), state);
        }
        let n = shape.num_elements();
        let mut param = param;
        #[cfg(test)]
        FUSED_STEPS.with(|c| c.set(c.get() + 1));
        let (time, m, v) = match moments {
            Some((time, mut m, mut v)) => {
                let coefs = Coefs::new(self, lr, time + 1);
                step_in_place(
                    &mut param.storage_mut::<f32>()[..n],
                    &grad.storage::<f32>()[..n],
                    &mut m.storage_mut::<f32>()[..n],
                    &mut v.storage_mut::<f32>()[..n],
                    &coefs,
                );
                (time + 1, m, v)
            }
            None => {
                let coefs = Coefs::new(self, lr, 1);
                let (m, v) = first_step_in_place(
                    &mut param.storage_mut::<f32>()[..n],
                    &grad.storage::<f32>()[..n],
                    &coefs,
                );
                let tensor = |x| FlexTensor::from_data(TensorData::new(x, shape.clone()));
                (1, tensor(m), tensor(v))
            }
        };
        let state = AdamState::new(AdaptiveMomentumState::new(time, tensor_of(m), tensor_of(v)));
        (tensor_of(param), Some(state))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        <Adam as Optimizer>::to_device(state, device)
    }
}

/// The step's scalars.
struct Coefs {
    beta_1: f32,
    beta_2: f32,
    lr: f32,
    /// `sqrt(1 - b2^t) / (1 - b1^t)`.
    factor: f32,
    /// `eps sqrt(1 - b2^t)`.
    epsilon: f32,
}

impl Coefs {
    /// The scalars of step `time` (1 for the first), in Burn's order and precision (its scalar
    /// operations on `f32` tensors use `f32`).
    fn new(adam: &FusedAdam, lr: LearningRate, time: usize) -> Self {
        let t = time as i32;
        let (beta_1, beta_2) = (adam.beta_1, adam.beta_2);
        let bias_correction2_sqrt = (1.0 - beta_2.powi(t)).sqrt();
        Self {
            beta_1,
            beta_2,
            lr: lr as f32,
            factor: bias_correction2_sqrt / (1.0 - beta_1.powi(t)),
            epsilon: adam.epsilon * bias_correction2_sqrt,
        }
    }
}

/// One Adam step over the buffers, operation for operation as Burn's `Adam`.
fn step_in_place(param: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32], c: &Coefs) {
    let (b1, b2) = (c.beta_1, c.beta_2);
    let (f1, f2) = (1.0 - b1, 1.0 - b2);
    for (((p, &g), m), v) in param
        .iter_mut()
        .zip(grad)
        .zip(m.iter_mut())
        .zip(v.iter_mut())
    {
        *m = *m * b1 + g * f1;
        *v = *v * b2 + (g * g) * f2;
        let update = (*m * c.factor) / (v.sqrt() + c.epsilon);
        *p -= update * c.lr;
    }
}

/// Burn's first step, which starts the moments at `g (1 - b1)` and `g^2 (1 - b2)` (not from
/// zero moments: `0 b1 + (-0)` would turn a gradient's `-0` into `+0`); returns the moments.
fn first_step_in_place(param: &mut [f32], grad: &[f32], c: &Coefs) -> (Vec<f32>, Vec<f32>) {
    let (f1, f2) = (1.0 - c.beta_1, 1.0 - c.beta_2);
    let mut m = Vec::with_capacity(grad.len());
    let mut v = Vec::with_capacity(grad.len());
    for (p, &g) in param.iter_mut().zip(grad) {
        let (mi, vi) = (g * f1, (g * g) * f2);
        m.push(mi);
        v.push(vi);
        let update = (mi * c.factor) / (vi.sqrt() + c.epsilon);
        *p -= update * c.lr;
    }
    (m, v)
}

/// Whether a buffer holds the tensor's values in order from its start.
fn contiguous(t: &FlexTensor) -> bool {
    t.layout().is_contiguous() && t.layout().start_offset() == 0
}

fn tensor_of<const D: usize>(t: FlexTensor) -> Tensor<D> {
    Tensor::from_primitive::<Flex>(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(rng: &mut ChaCha8Rng, shape: [usize; 2], scale: f32) -> Tensor<2> {
        let n = shape[0] * shape[1];
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-scale..scale)).collect();
        Tensor::from_data(TensorData::new(v, shape), &Device::flex())
    }

    fn bits(t: &Tensor<2>) -> Vec<u32> {
        crate::tensor::to_f32s(t.clone())
            .iter()
            .map(|x| x.to_bits())
            .collect()
    }

    /// Twenty steps with gradients over many magnitudes (and exact zeros), at two learning
    /// rates: parameters and both moments agree with Burn's `Adam` in every bit.
    #[test]
    fn fused_steps_are_bit_identical_to_burns_adam() {
        fused_steps_match_burns(0.9, 0.999, 1e-8);
        fused_steps_match_burns(0.8, 0.99, 1e-5);
    }

    fn fused_steps_match_burns(beta_1: f32, beta_2: f32, epsilon: f32) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let fused = FusedAdam::with_betas(beta_1, beta_2, epsilon);
        let burn = AdamConfig::new()
            .with_beta_1(beta_1)
            .with_beta_2(beta_2)
            .with_epsilon(epsilon)
            .build();
        let mut p_fused = random(&mut rng, [37, 5], 1.0);
        let mut p_burn = p_fused.clone();
        FUSED_STEPS.with(|c| c.set(0));
        let (mut s_fused, mut s_burn) = (None, None);
        for step in 0..20 {
            let scale = [1e-6, 1e-2, 1.0, 30.0][step % 4];
            let mut g = random(&mut rng, [37, 5], scale);
            if step % 10 == 0 {
                // Exact zeros of both signs, from the first step on.
                let zeros = g.clone().lower_elem(0.0);
                g = g.mask_fill(zeros, 0.0) * random(&mut rng, [37, 5], 1.0).sign();
            }
            let lr = if step < 10 { 3e-4 } else { 1e-3 };
            (p_fused, s_fused) = fused.step(lr, p_fused, g.clone(), s_fused);
            (p_burn, s_burn) = burn.step(lr, p_burn, g, s_burn);
            assert_eq!(
                bits(&p_fused),
                bits(&p_burn),
                "parameters after step {step}"
            );
            let (f, b) = (
                &s_fused.as_ref().unwrap().momentum,
                &s_burn.as_ref().unwrap().momentum,
            );
            assert_eq!(f.time, b.time);
            assert_eq!(
                bits(&f.moment_1),
                bits(&b.moment_1),
                "first moment after step {step}"
            );
            assert_eq!(
                bits(&f.moment_2),
                bits(&b.moment_2),
                "second moment after step {step}"
            );
        }
        // Every step took the one-pass loop, not Burn's Adam.
        assert_eq!(
            FUSED_STEPS.with(|c| c.get()),
            20,
            "betas {beta_1}, {beta_2}"
        );
    }

    /// A strided (transposed) parameter goes through Burn's Adam and gives its result.
    #[test]
    fn a_strided_parameter_takes_burns_step() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let p = random(&mut rng, [6, 4], 1.0).transpose();
        let g = random(&mut rng, [4, 6], 1.0);
        let (a, _) = FusedAdam::new(1e-8).step(1e-2, p.clone(), g.clone(), None);
        let (b, _) = AdamConfig::new()
            .with_epsilon(1e-8)
            .build()
            .step(1e-2, p, g, None);
        assert_eq!(bits(&a), bits(&b));
    }
}
