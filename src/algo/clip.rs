use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

/// Clips `grads` of `module` so that their global L2 norm (over all of the module's parameters
/// together, like PyTorch's `clip_grad_norm_`) is at most `max_norm`; returns the norm before
/// clipping.
///
/// Burn's `GradientClippingConfig::Norm` clips each parameter tensor on its own, which is not
/// what the paper does. As in PyTorch, the scale is `max_norm / (norm + 1e-6)` when it is below 1.
pub fn clip_grad_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let mut norm = SquaredNorm { grads, total: None };
    module.visit(&mut norm);
    let total = norm
        .total
        .map_or(0.0, |t| t.into_scalar::<f32>() as f64)
        .sqrt();
    let scale = max_norm / (total + 1e-6);
    if scale < 1.0 {
        module.visit(&mut Scale { grads, scale });
    }
    total
}

struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let s = g.powi_scalar(2).sum();
            self.total = Some(match self.total.take() {
                Some(t) => t + s,
                None => s,
            });
        }
    }
}

struct Scale<'a> {
    grads: &'a mut GradientsParams,
    scale: f64,
}

impl ModuleVisitor for Scale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register::<D>(param.id, g.mul_scalar(self.scale));
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::module::Module;
    use burn::optim::GradientsParams;
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::SeedableRng;

    use super::clip_grad_norm;
    use crate::nn::CriticConfig;
    use crate::tensor::to_f32s;

    /// Gradients of a small critic for a fixed loss, and their flat values.
    fn grads() -> (crate::nn::Critic, GradientsParams) {
        let device = Device::flex().autodiff();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let critic = CriticConfig { hidden: vec![3] }.init(2, &mut rng, &device);
        let obs = Tensor::<2>::from_data(
            TensorData::new(vec![1.0f32, -2.0, 0.5, 3.0], [2, 2]),
            &device,
        );
        let loss = (critic.forward(obs) - 40.0).powi_scalar(2).mean();
        let grads = GradientsParams::from_grads(loss.backward(), &critic);
        (critic, grads)
    }

    fn flat(critic: &crate::nn::Critic, grads: &GradientsParams) -> Vec<f32> {
        let mut out = Vec::new();
        for layer in critic.body.layers.iter().chain([&critic.head]) {
            out.extend(to_f32s(grads.get::<2>(layer.weight.id).unwrap()));
            out.extend(to_f32s(
                grads.get::<1>(layer.bias.as_ref().unwrap().id).unwrap(),
            ));
        }
        out
    }

    #[test]
    fn clipping_scales_all_parameters_together_to_the_global_norm() {
        let (critic, mut g) = grads();
        let before = flat(&critic, &g);
        let norm = before
            .iter()
            .map(|x| (*x as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(norm > 1.0, "test needs a large gradient, got {norm}");
        let reported = clip_grad_norm(&critic, &mut g, 1.0);
        assert!((reported - norm).abs() < 1e-3 * norm);
        let after = flat(&critic, &g);
        let new_norm = after
            .iter()
            .map(|x| (*x as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((new_norm - 1.0).abs() < 1e-4, "clipped norm {new_norm}");
        // One common factor, so directions are kept (per-tensor clipping would break this).
        for (a, b) in before.iter().zip(&after) {
            assert!((*a as f64 / norm - *b as f64).abs() < 1e-5);
        }
        assert_eq!(critic.num_params(), before.len());
    }

    #[test]
    fn small_gradients_are_left_alone() {
        let (critic, mut g) = grads();
        let before = flat(&critic, &g);
        clip_grad_norm(&critic, &mut g, 1e9);
        assert_eq!(flat(&critic, &g), before);
    }
}
