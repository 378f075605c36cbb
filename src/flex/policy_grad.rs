//! The policy-gradient losses of a Gaussian policy and their gradients, computed without the
//! autodiff graph on Burn's flex backend: PPO's clipped surrogate
//! ([`clipped_surrogate_and_grads`]) and VPG's `-mean(log pi(a|s) A)`
//! ([`vanilla_pg_and_grads`]).
//!
//! PPO takes 320 actor steps per iteration on minibatches of 64, where registering each
//! operation in Burn's graph costs more than the operations, and the graph's global lock slows
//! the critic's steps on the other thread; VPG's one full-batch step runs beside the critic's
//! value steps too. As [`super::value_grad::value_loss_and_grads`] does for the critic, this computes what
//! autodiff computes for [`crate::nn::gaussian_log_prob`], the loss over the log-densities (for
//! PPO the ratio, `clamp` (Burn's default, two masked fills), `min_pair` (a mask and
//! `mask_where`) and the mean; for VPG the product and the mean) and the optional entropy
//! bonus, forward and then backward in autodiff's order, and then the network's backward pass
//! through [`super::backprop`]. The elementwise steps are loops over the batch with the same
//! `f32` operations as flex's (each a single IEEE operation or libm's `expf`, scalars converted
//! as flex converts them); the reductions are flex's own. Losses and gradients are bit for bit
//! those of `loss.backward()` (`the_gradient_is_bit_identical_to_autodiffs` and
//! `the_vanilla_gradient_is_bit_identical_to_autodiffs`). Categorical policies, other backends
//! and dtypes return `None`, and the caller takes the autodiff path.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::backend::ops::FloatTensorOps;
use burn::optim::GradientsParams;
use burn::tensor::{DType, Scalar, Tensor};

use super::backprop;
use super::raw::{primitive, tensor, values};
use crate::nn::Actor;
use crate::nn::distribution::HALF_LN_2PI;

#[cfg(test)]
thread_local! {
    /// Policy steps this path computed on this thread (tests check that the trainers took it).
    pub(crate) static OWN_STEPS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// What [`clipped_surrogate_and_grads`] computes for one minibatch.
pub struct SurrogateGrads {
    /// The loss minimised: the clipped surrogate, less `entropy_coef` times the entropy.
    pub loss: f64,
    /// The clipped surrogate `-mean(min(r A, clip(r, 1 - eps, 1 + eps) A))` alone.
    pub policy_loss: f64,
    /// `log pi(a|s) - log pi_old(a|s)` of each transition.
    pub log_ratio: Vec<f32>,
    /// The gradient of `loss` with respect to the actor's parameters.
    pub grads: GradientsParams,
}

/// What [`vanilla_pg_and_grads`] computes for a batch.
pub struct PolicyGrads {
    /// The loss minimised: `-mean(log pi(a|s) A)`, less `entropy_coef` times the entropy.
    pub loss: f64,
    /// `-mean(log pi(a|s) A)` alone.
    pub policy_loss: f64,
    /// `log pi(a|s)` of each transition, under the parameters the gradient is taken at.
    pub log_prob: Vec<f32>,
    /// The gradient of `loss` with respect to the actor's parameters.
    pub grads: GradientsParams,
}

/// PPO's loss for `actor` on a minibatch and its gradient; `None` where this path does not
/// apply (see the module's doc).
///
/// # Shapes
/// `obs: [batch, obs_dim]`, `actions: [batch, act]`, `advantages` and `old_log_prob`:
/// `[batch]` (tensors of either device kind).
pub fn clipped_surrogate_and_grads(
    actor: &Actor,
    obs: &Tensor<2>,
    actions: &Tensor<2>,
    advantages: &Tensor<1>,
    old_log_prob: &Tensor<1>,
    clip_epsilon: f64,
    entropy_coef: f64,
) -> Option<SurrogateGrads> {
    let mut log_ratio = Vec::new();
    let vectors = [advantages, old_log_prob];
    let step = gaussian_loss_and_grads(
        actor,
        obs,
        actions,
        vectors,
        entropy_coef,
        |lp, [adv, old]| {
            // `clamp` is `clamp_min(clamp_max(r))`, each a masked fill, and `min_pair` takes the
            // clipped term where it is lower.
            let batch = lp.len();
            let (lo, hi) = ((1.0 - clip_epsilon) as f32, (1.0 + clip_epsilon) as f32);
            let mut terms = Vec::with_capacity(batch);
            for i in 0..batch {
                let log_ratio = lp[i] - old[i];
                let ratio = log_ratio.exp();
                let unclipped = ratio * adv[i];
                let above = ratio > hi;
                let capped = if above { hi } else { ratio };
                let below = capped < lo;
                let clipped = (if below { lo } else { capped }) * adv[i];
                let take_clipped = clipped < unclipped;
                terms.push(Term {
                    log_ratio,
                    ratio,
                    above,
                    below,
                    take_clipped,
                    objective: if take_clipped { clipped } else { unclipped },
                });
            }
            let objective = tensor(terms.iter().map(|t| t.objective).collect(), &[batch]);
            let loss = Flex::float_neg(Flex::float_mean(objective));
            // The seed 1 reaches the surrogate unchanged (also through `loss = surrogate - bonus`);
            // its `neg` and `mean` give each term `1 * (1 / batch) * -1`, which is exactly
            // `-(1 / batch)` in `f32`.
            let g_objective = -((1.0 / batch as f64) as f32);
            let mut g_log_prob = Vec::with_capacity(batch);
            for (t, adv) in terms.iter().zip(adv.iter()) {
                let (g_unclipped, g_clipped) = if t.take_clipped {
                    (0.0, g_objective)
                } else {
                    (g_objective, 0.0)
                };
                let g_capped = if t.below { 0.0 } else { g_clipped * adv };
                let g_ratio_clipped = if t.above { 0.0 } else { g_capped };
                g_log_prob.push((g_unclipped * adv + g_ratio_clipped) * t.ratio);
            }
            log_ratio = terms.iter().map(|t| t.log_ratio).collect();
            Objective { loss, g_log_prob }
        },
    )?;
    Some(SurrogateGrads {
        loss: step.loss,
        policy_loss: step.policy_loss,
        log_ratio,
        grads: step.grads,
    })
}

/// VPG's loss `-mean(log pi(a|s) A)` for `actor` on a batch (less `entropy_coef` times the
/// entropy) and its gradient; `None` where this path does not apply (see the module's doc).
///
/// # Shapes
/// `obs: [batch, obs_dim]`, `actions: [batch, act]`, `advantages: [batch]` (tensors of either
/// device kind).
pub fn vanilla_pg_and_grads(
    actor: &Actor,
    obs: &Tensor<2>,
    actions: &Tensor<2>,
    advantages: &Tensor<1>,
    entropy_coef: f64,
) -> Option<PolicyGrads> {
    gaussian_loss_and_grads(
        actor,
        obs,
        actions,
        [advantages],
        entropy_coef,
        |lp, [adv]| {
            let batch = lp.len();
            let product = lp.iter().zip(adv.iter()).map(|(l, a)| l * a).collect();
            let loss = Flex::float_neg(Flex::float_mean(tensor(product, &[batch])));
            // As for PPO's surrogate, `neg` and `mean` give each product `-(1 / batch)`; the
            // product's backward multiplies that by the advantage.
            let g_product = -((1.0 / batch as f64) as f32);
            let g_log_prob = adv.iter().map(|a| g_product * a).collect();
            Objective { loss, g_log_prob }
        },
    )
}

/// A policy loss over the log-densities, for [`gaussian_loss_and_grads`].
struct Objective {
    /// The loss, a one-element tensor.
    loss: FlexTensor,
    /// Its gradient with respect to each transition's log-density.
    g_log_prob: Vec<f32>,
}

/// The Gaussian log-density of `actions` under `actor` and its backward pass around
/// `objective`, which maps the log-densities and the values of `vectors` (`[batch]` each) to
/// the policy loss and its gradient; adds the entropy bonus and runs the network's backward
/// pass. `None` where this path does not apply.
fn gaussian_loss_and_grads<const V: usize>(
    actor: &Actor,
    obs: &Tensor<2>,
    actions: &Tensor<2>,
    vectors: [&Tensor<1>; V],
    entropy_coef: f64,
    objective: impl FnOnce(&[f32], [&[f32]; V]) -> Objective,
) -> Option<PolicyGrads> {
    let log_std_param = actor.log_std.as_ref()?;
    let inputs = [obs, actions].map(|t| t.clone().inner());
    let vectors = vectors.map(|t| t.clone().inner());
    let on_flex = crate::device::DeviceSpec::is_flex(&inputs[0].device());
    let dtypes: Vec<DType> = inputs
        .iter()
        .map(|t| t.dtype())
        .chain(vectors.iter().map(|t| t.dtype()))
        .chain([log_std_param.val().dtype()])
        .collect();
    if !backprop::applies(&actor.body, &actor.head, &dtypes, on_flex) {
        return None;
    }
    let [batch, act] = inputs[1].dims();
    let [obs, actions] = inputs.map(primitive);
    let vectors = vectors.map(primitive);
    let vectors = vectors.each_ref().map(|t| values(t));

    // The Gaussian log-density, as `gaussian_log_prob` builds it: `diff = a - mean`,
    // `z = diff / std`, `per_dim = z z (-0.5) - log_std - c`, summed over the action.
    let forward = backprop::forward(&actor.body, &actor.head, obs);
    let log_std = backprop::param(log_std_param);
    let (mean, actions, ls) = (values(&forward.out), values(&actions), values(&log_std));
    let std: Vec<f32> = ls.iter().map(|l| l.exp()).collect();
    let (minus_half, c) = (-0.5_f64 as f32, HALF_LN_2PI as f32);
    let n = batch * act;
    let (mut diff, mut z, mut per_dim) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for k in 0..n {
        let j = k % act;
        diff[k] = actions[k] - mean[k];
        z[k] = diff[k] / std[j];
        per_dim[k] = ((z[k] * z[k]) * minus_half - ls[j]) - c;
    }
    let log_prob = Flex::float_sum_dim(tensor(per_dim, &[batch, act]), 1);
    let log_prob = values(&log_prob).into_owned();

    let Objective {
        loss: policy_loss,
        g_log_prob,
    } = objective(&log_prob, vectors.each_ref().map(|v| &**v));
    let policy_loss_value = value(&policy_loss);
    let entropy_coef = (entropy_coef != 0.0).then_some(entropy_coef);
    let loss_value = entropy_coef.map_or(policy_loss_value, |coef| {
        let terms = Flex::float_add_scalar(log_std.clone(), scalar(0.5 + HALF_LN_2PI));
        let weighted = Flex::float_mul_scalar(Flex::float_sum(terms), scalar(coef));
        value(&Flex::float_sub(policy_loss, weighted))
    });

    // Backward from the log-densities down, step by step as autodiff takes them.
    let g_log_prob = Flex::float_sum_dim(tensor(g_log_prob, &[batch, 1]), 1);
    let g_log_prob = values(&g_log_prob);
    let (mut g_centred_neg, mut g_std_terms, mut g_out) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for k in 0..n {
        let (i, j) = (k / act, k % act);
        // The sum's backward multiplies by ones, which is exact.
        let g_per_dim = g_log_prob[i];
        g_centred_neg[k] = -g_per_dim;
        let g_z2 = g_per_dim * minus_half;
        let g_z = g_z2 * z[k] + g_z2 * z[k];
        g_out[k] = -(g_z * (1.0 / std[j]));
        g_std_terms[k] = g_z * (-diff[k] / (std[j] * std[j]));
    }
    // The two broadcasts of `log_std` over the batch sum their gradients over it.
    let g_direct = Flex::float_sum_dim(tensor(g_centred_neg, &[batch, act]), 0);
    let g_std = Flex::float_sum_dim(tensor(g_std_terms, &[batch, act]), 0);
    let (g_direct, g_std) = (values(&g_direct), values(&g_std));
    let g_log_std: Vec<f32> = (0..act).map(|j| g_std[j] * std[j] + g_direct[j]).collect();
    let mut g_log_std = tensor(g_log_std, &[act]);
    if let Some(coef) = entropy_coef {
        // `- coef * sum(log_std + c)`: each log-std gets `1 * (-1 * coef)`.
        let g_weighted = Flex::float_neg(Flex::float_ones(
            [1].into(),
            &Default::default(),
            F32.into(),
        ));
        let g_entropy = Flex::float_mul_scalar(g_weighted, scalar(coef));
        let ones = Flex::float_ones([act].into(), &Default::default(), F32.into());
        let g_terms = Flex::float_mul(ones, Flex::float_reshape(g_entropy, [1].into()));
        g_log_std = Flex::float_add(g_log_std, g_terms);
    }

    let mut grads = GradientsParams::new();
    let g_out = tensor(g_out, &[batch, act]);
    backprop::backward(&actor.body, &actor.head, forward, g_out, &mut grads);
    backprop::register::<1>(&mut grads, log_std_param.id, g_log_std);
    #[cfg(test)]
    OWN_STEPS.with(|c| c.set(c.get() + 1));
    Some(PolicyGrads {
        loss: loss_value,
        policy_loss: policy_loss_value,
        log_prob,
        grads,
    })
}

const F32: DType = DType::F32;

/// What the backward pass needs of one transition's surrogate term.
struct Term {
    log_ratio: f32,
    ratio: f32,
    /// Whether `clamp_max` capped the ratio at `1 + eps`.
    above: bool,
    /// Whether `clamp_min` then raised it to `1 - eps`.
    below: bool,
    /// Whether `min_pair` took the clipped term.
    take_clipped: bool,
    objective: f32,
}

fn scalar(x: f64) -> Scalar {
    Scalar::new(x, &F32)
}

/// The value of a one-element tensor.
fn value(t: &FlexTensor) -> f64 {
    f64::from(values(t)[0])
}

#[cfg(test)]
mod tests {
    use super::backprop::testing::{assert_layer_grads_identical, bits};
    use super::*;
    use crate::nn::ActorConfig;
    use burn::tensor::{Device, TensorData};
    use critic_envs::{BoxSpace, Space};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A Gaussian actor with `hidden` layers for `obs_dim` observations and `act` actions, and
    /// a batch of observations uniform in +-3 and actions in +-2, on flex with autodiff.
    fn case(
        rng: &mut ChaCha8Rng,
        batch: usize,
        obs_dim: usize,
        act: usize,
        hidden: Vec<usize>,
    ) -> (Actor, Tensor<2>, Tensor<2>) {
        let device = Device::flex().autodiff();
        let space = Space::Box(BoxSpace::uniform(-1.0, 1.0, act));
        let actor = ActorConfig {
            hidden,
            log_std_init: -0.5,
        }
        .init(obs_dim, &space, rng, &device);
        let mut tensor = |n: usize, s: f32, dims: [usize; 2]| {
            let v: Vec<f32> = (0..n).map(|_| rng.random_range(-s..s)).collect();
            Tensor::<2>::from_data(TensorData::new(v, dims), &device)
        };
        let obs = tensor(batch * obs_dim, 3.0, [batch, obs_dim]);
        let actions = tensor(batch * act, 2.0, [batch, act]);
        (actor, obs, actions)
    }

    /// The loss of a policy step: `policy_loss` less `coef` times the entropy (none at 0).
    fn with_bonus(policy_loss: &Tensor<1>, dist: &crate::nn::PolicyOutput, coef: f64) -> Tensor<1> {
        if coef == 0.0 {
            policy_loss.clone()
        } else {
            policy_loss.clone() - dist.mean_entropy().mul_scalar(coef)
        }
    }

    /// `n` values uniform in `+-s`, on flex with autodiff.
    fn uniform(rng: &mut ChaCha8Rng, n: usize, s: f32) -> Tensor<1> {
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-s..s)).collect();
        Tensor::<1>::from_data(TensorData::new(v, [n]), &Device::flex().autodiff())
    }

    /// The own path's `(loss, policy loss, gradients)` are autodiff's bits for `loss` (whose
    /// policy-loss part is `policy_loss`); `case` names the batch, action size and entropy
    /// coefficient in a failure.
    fn assert_identical(
        actor: &Actor,
        own: (f64, f64, GradientsParams),
        loss: Tensor<1>,
        policy_loss: Tensor<1>,
        case: (usize, usize, f64),
    ) {
        let value = |t: Tensor<1>| crate::tensor::to_f32s(t.detach())[0].to_bits();
        assert_eq!(
            (own.1 as f32).to_bits(),
            value(policy_loss),
            "policy loss, {case:?}"
        );
        assert_eq!(
            (own.0 as f32).to_bits(),
            value(loss.clone()),
            "loss, {case:?}"
        );
        let auto = GradientsParams::from_grads(loss.backward(), actor);
        assert_layer_grads_identical(&actor.body, &actor.head, &own.2, &auto);
        let log_std = actor.log_std.as_ref().unwrap().id;
        assert_eq!(
            bits(own.2.get::<1>(log_std).unwrap()),
            bits(auto.get::<1>(log_std).unwrap()),
            "log-std gradient, {case:?}"
        );
    }

    /// Loss, policy loss, log ratios and every parameter's gradient against autodiff's, bit
    /// for bit: PPO's minibatch and a full batch, one to three hidden layers, one to eight
    /// action dimensions, ratios on both sides of the clip range, advantages of both signs,
    /// with and without an entropy bonus.
    #[test]
    fn the_gradient_is_bit_identical_to_autodiffs() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (batch, obs_dim, act, hidden, coef) in [
            (64, 11, 3, vec![64, 64], 0.0),
            (64, 17, 6, vec![64, 64], 0.01),
            (2048, 17, 6, vec![64, 64], 0.0),
            (37, 3, 1, vec![16], 0.0),
            (100, 5, 8, vec![8, 12, 4], 0.5),
        ] {
            let (mut actor, obs, actions) = case(&mut rng, batch, obs_dim, act, hidden);
            // A larger head than the initial 0.01 gain gives, so ratios move.
            let head = actor.head.weight.val().mul_scalar(50.0).detach();
            actor.head.weight = burn::module::Param::from_tensor(head);
            let adv = uniform(&mut rng, batch, 5.0);
            let noise = uniform(&mut rng, batch, 0.6);
            let dist = actor.forward(obs.clone());
            let old = (dist.log_prob(actions.clone()).detach() + noise).detach();

            let own = clipped_surrogate_and_grads(&actor, &obs, &actions, &adv, &old, 0.2, coef)
                .expect("flex f32");
            let (pg_loss, log_ratio) =
                crate::algo::clipped_surrogate(&dist, actions, adv, old, 0.2);
            let ratios = crate::tensor::to_f32s(log_ratio.clone().detach());
            let outside = ratios
                .iter()
                .filter(|r| ((**r as f64).exp() - 1.0).abs() > 0.2);
            assert!(
                outside.count() > batch / 10,
                "the test needs clipped ratios"
            );
            let loss = with_bonus(&pg_loss, &dist, coef);
            let own_ratios: Vec<u32> = own.log_ratio.iter().map(|x| x.to_bits()).collect();
            assert_eq!(own_ratios, bits(log_ratio.detach()));
            let own = (own.loss, own.policy_loss, own.grads);
            assert_identical(&actor, own, loss, pg_loss, (batch, act, coef));
        }
    }

    /// VPG's loss, its parts and every parameter's gradient against autodiff's (the loss as
    /// `Vpg::update_actor` builds it), bit for bit: full batches and small ones, one to three
    /// hidden layers, one to eight action dimensions, with and without an entropy bonus.
    #[test]
    fn the_vanilla_gradient_is_bit_identical_to_autodiffs() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (batch, obs_dim, act, hidden, coef) in [
            (2048, 17, 6, vec![64, 64], 0.0),
            (2048, 11, 3, vec![64, 64], 0.01),
            (37, 3, 1, vec![16], 0.0),
            (100, 5, 8, vec![8, 12, 4], 0.5),
        ] {
            let (actor, obs, actions) = case(&mut rng, batch, obs_dim, act, hidden);
            let adv = uniform(&mut rng, batch, 5.0);

            let own = vanilla_pg_and_grads(&actor, &obs, &actions, &adv, coef).expect("flex f32");
            let dist = actor.forward(obs);
            let log_prob = dist.log_prob(actions);
            let pg_loss = (log_prob.clone() * adv).mean().neg();
            let loss = with_bonus(&pg_loss, &dist, coef);
            let own_log_prob: Vec<u32> = own.log_prob.iter().map(|x| x.to_bits()).collect();
            assert_eq!(own_log_prob, bits(log_prob.detach()));
            let own = (own.loss, own.policy_loss, own.grads);
            assert_identical(&actor, own, loss, pg_loss, (batch, act, coef));
        }
    }

    /// Categorical policies, and other backends, are sent to autodiff.
    #[test]
    fn categorical_policies_take_autodiff() {
        let device = Device::flex().autodiff();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let actor = ActorConfig::default().init(3, &Space::Discrete(2), &mut rng, &device);
        let obs = Tensor::<2>::zeros([4, 3], &device);
        let actions = Tensor::<2>::zeros([4, 1], &device);
        let v = Tensor::<1>::zeros([4], &device);
        assert!(clipped_surrogate_and_grads(&actor, &obs, &actions, &v, &v, 0.2, 0.0).is_none());
        assert!(vanilla_pg_and_grads(&actor, &obs, &actions, &v, 0.0).is_none());
    }

    #[cfg(feature = "ndarray")]
    #[test]
    fn other_backends_take_autodiff() {
        let device = super::backprop::testing::ndarray_autodiff();
        let space = Space::Box(BoxSpace::uniform(-1.0, 1.0, 2));
        let actor =
            ActorConfig::default().init(3, &space, &mut ChaCha8Rng::seed_from_u64(1), &device);
        let obs = Tensor::<2>::zeros([4, 3], &device);
        let actions = Tensor::<2>::zeros([4, 2], &device);
        let v = Tensor::<1>::zeros([4], &device);
        assert!(clipped_surrogate_and_grads(&actor, &obs, &actions, &v, &v, 0.2, 0.0).is_none());
        assert!(vanilla_pg_and_grads(&actor, &obs, &actions, &v, 0.0).is_none());
    }
}
