//! The experiment knobs of the update (`normalize_advantages`, `entropy_coef`), each against a
//! case computed by hand.

use burn::tensor::{Device, Tensor, TensorData};
use critic_envs::{BoxSpace, Space};
use rand::SeedableRng;

use super::*;
use crate::nn::{ActorConfig, CriticConfig, PolicyOutput};
use crate::tensor::to_f32s;

fn device() -> Device {
    Device::flex().autodiff()
}

/// A small agent for 2-d observations and 1-d actions, the same for a given seed.
fn agent(seed: u64) -> Agent {
    let device = device();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let space = Space::Box(BoxSpace::new(vec![-1.0], vec![1.0]));
    let actor = ActorConfig {
        hidden: vec![4],
        log_std_init: -0.5,
    }
    .init(2, &space, &mut rng, &device);
    let critic = CriticConfig { hidden: vec![4] }.init(2, &mut rng, &device);
    Agent::new(actor, critic, 1e-2, 1e-2, 1e-8, 1.0)
}

/// Four transitions with the given advantages.
fn batch(advantages: &[f64]) -> Batch {
    Batch::new(
        &[0.5, -1.0, 1.5, 0.25, -0.75, 2.0, 1.0, 1.0],
        &[0.3, -0.2, 0.9, -1.1],
        advantages,
        &[1.0, -2.0, 0.5, 3.0],
        &device(),
    )
}

/// The actor's mean actions on the batch's observations and its log-std, flat.
fn actor_output(agent: &Agent) -> Vec<f32> {
    match agent.actor.forward(batch(&[0.0; 4]).obs) {
        PolicyOutput::Gaussian { mean, log_std } => {
            let mut v = to_f32s(mean);
            v.extend(to_f32s(log_std));
            v
        }
        _ => unreachable!("the built-in actor on a Box is a Gaussian"),
    }
}

fn assert_close(a: &[f32], b: &[f32], tol: f32) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol, "{a:?} vs {b:?}");
    }
}

#[test]
fn advantages_are_normalised_with_the_unbiased_std() {
    // mean 2.5; squared deviations 2.25 + 0.25 + 0.25 + 2.25 = 5; unbiased var 5 / 3,
    // std 1.2909944; (A - 2.5) / (1.2909944 + 1e-8).
    let a = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, 2.0, 3.0, 4.0], [4]), &device());
    let n = to_f32s(normalize_advantages(a));
    assert_close(&n, &[-1.161895, -0.387298, 0.387298, 1.161895], 1e-6);
    // Two values are always -1/sqrt(2) and 1/sqrt(2).
    let a = Tensor::<1>::from_data(TensorData::new(vec![-3.0f32, 5.0], [2]), &device());
    assert_close(
        &to_f32s(normalize_advantages(a)),
        &[-0.707107, 0.707107],
        1e-6,
    );
}

#[test]
fn vpg_normalises_the_whole_batch_and_leaves_the_value_targets() {
    let vpg = Vpg { value_steps: 2 };
    let raw = [1.0, 2.0, 3.0, 4.0];
    // By hand, as in the test above.
    let by_hand = [-1.161895, -0.387298, 0.387298, 1.161895];
    let mut on = agent(3);
    on.normalize_advantages = true;
    let stats_on = vpg
        .update(
            &mut on,
            &batch(&raw),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
        )
        .unwrap();
    let mut off = agent(3);
    let stats_off = vpg
        .update(
            &mut off,
            &batch(&by_hand),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
        )
        .unwrap();
    assert_close(&actor_output(&on), &actor_output(&off), 1e-6);
    assert!((stats_on.policy_loss - stats_off.policy_loss).abs() < 1e-6);
    // The critic saw the same targets either way.
    assert_eq!(stats_on.value_loss_after, stats_off.value_loss_after);
    // And the raw advantages give another policy.
    let mut raw_agent = agent(3);
    vpg.update(
        &mut raw_agent,
        &batch(&raw),
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
    )
    .unwrap();
    assert!(actor_output(&raw_agent) != actor_output(&off));
}

#[test]
fn ppo_normalises_each_minibatch_on_its_own() {
    let ppo = Ppo {
        epochs: 1,
        minibatch_size: 2,
        clip_epsilon: 0.2,
    };
    // Minibatches {3, 0} and {1, 2}; a minibatch of two normalises to -+1/sqrt(2) by the
    // order of its values.
    let plan = UpdatePlan {
        orders: vec![vec![3, 0, 1, 2]],
    };
    let raw = [10.0, -1.0, 3.0, 2.0];
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let by_hand = [s, -s, s, -s];
    let run = |agent: &mut Agent, advantages: &[f64]| {
        let b = batch(advantages);
        let (mut actor, mut critic) = agent.split();
        let a = ppo.update_actor(&mut actor, &b, &plan).unwrap();
        let c = ppo.update_critic(&mut critic, &b, &plan).unwrap();
        UpdateStats::of(a, c)
    };
    let mut on = agent(4);
    on.normalize_advantages = true;
    let stats_on = run(&mut on, &raw);
    let mut off = agent(4);
    let stats_off = run(&mut off, &by_hand);
    assert_close(&actor_output(&on), &actor_output(&off), 1e-6);
    assert_eq!(stats_on.value_loss_after, stats_off.value_loss_after);
    // The raw advantages give another policy.
    let mut raw_agent = agent(4);
    run(&mut raw_agent, &raw);
    assert!(actor_output(&raw_agent) != actor_output(&off));
}

/// The log-std of a Gaussian agent's actor.
fn log_std(agent: &Agent) -> f32 {
    *actor_output(agent).last().unwrap()
}

#[test]
fn the_entropy_bonus_raises_the_gaussian_log_std_by_hand() {
    // With zero advantages the only gradient is that of -c * entropy, and the Gaussian's
    // entropy is sum(log_std) + const: d/d log_std = -c = -0.1, nothing else moves. An Adam
    // step from fresh moments moves log_std by lr * g / (|g| + eps) = 1e-2 * 0.1 / (0.1 +
    // 1e-8), so -0.5 becomes -0.49 after one step (VPG) and -0.48 after two (PPO, two
    // minibatches of 2); the global norm 0.1 is under the clip of 1.
    let zero = batch(&[0.0; 4]);
    let mut vpg_agent = agent(5);
    vpg_agent.entropy_coef = 0.1;
    let before = actor_output(&vpg_agent);
    let stats = Vpg { value_steps: 1 }
        .update(
            &mut vpg_agent,
            &zero,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
        )
        .unwrap();
    let after = actor_output(&vpg_agent);
    assert_eq!(&after[..4], &before[..4], "the means do not move");
    assert!(
        (log_std(&vpg_agent) - -0.49).abs() < 1e-6,
        "{}",
        log_std(&vpg_agent)
    );
    assert!((stats.policy_grad_norm - 0.1).abs() < 1e-6);
    assert_eq!(
        stats.policy_loss, 0.0,
        "the logged loss is the surrogate's, without the bonus"
    );
    // The entropy reported is the one before the step: 0.5 + 0.5 ln(2 pi) - 0.5.
    assert!(
        (stats.entropy - 0.918_938_5).abs() < 1e-6,
        "{}",
        stats.entropy
    );

    let mut ppo_agent = agent(5);
    ppo_agent.entropy_coef = 0.1;
    let ppo = Ppo {
        epochs: 1,
        minibatch_size: 2,
        clip_epsilon: 0.2,
    };
    ppo.update(
        &mut ppo_agent,
        &zero,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
    )
    .unwrap();
    assert_eq!(&actor_output(&ppo_agent)[..4], &before[..4]);
    assert!(
        (log_std(&ppo_agent) - -0.48).abs() < 1e-6,
        "{}",
        log_std(&ppo_agent)
    );

    // Without the bonus nothing moves at all.
    let mut none = agent(5);
    Vpg { value_steps: 1 }
        .update(
            &mut none,
            &zero,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
        )
        .unwrap();
    assert_eq!(actor_output(&none), before);
}

#[test]
fn the_entropy_bonus_raises_a_categorical_policys_entropy() {
    let device = device();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let actor = ActorConfig {
        hidden: vec![4],
        log_std_init: -0.5,
    }
    .init(2, &Space::Discrete(3), &mut rng, &device);
    let critic = CriticConfig { hidden: vec![4] }.init(2, &mut rng, &device);
    let make = |coef: f64| {
        let mut a = Agent::new(actor.clone(), critic.clone(), 1e-4, 1e-2, 1e-8, 1.0);
        a.entropy_coef = coef;
        a
    };
    let b = Batch::new(
        &[0.5, -1.0, 1.5, 0.25, -0.75, 2.0, 1.0, 1.0],
        &[0.0, 1.0, 2.0, 1.0],
        &[0.0; 4],
        &[1.0, -2.0, 0.5, 3.0],
        &device,
    );
    let entropy = |a: &Agent| scalar_of(a.actor.forward(b.obs.clone()).mean_entropy());
    let start = entropy(&make(0.0));
    for algo in [
        Algo::Vpg(Vpg { value_steps: 1 }),
        Algo::Ppo(Ppo {
            epochs: 2,
            minibatch_size: 4,
            clip_epsilon: 0.2,
        }),
    ] {
        let mut on = make(0.5);
        let stats = algo
            .update(&mut on, &b, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
            .unwrap();
        assert!((stats.entropy - start).abs() < 1e-6);
        assert!(entropy(&on) > start, "{} vs {start}", entropy(&on));
        let mut off = make(0.0);
        algo.update(&mut off, &b, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
            .unwrap();
        assert_eq!(
            entropy(&off),
            start,
            "zero advantages and no bonus: no step"
        );
    }
}

fn scalar_of(t: Tensor<1>) -> f64 {
    t.into_scalar::<f32>() as f64
}

/// The critic's values on the batch's observations.
fn critic_output(agent: &Agent) -> Vec<f32> {
    to_f32s(agent.critic.forward(batch(&[0.0; 4]).obs))
}

#[test]
fn a_full_batch_ppo_epoch_takes_one_actor_and_one_critic_step() {
    // One epoch with the whole batch as its minibatch is one step of each network: at the
    // step the ratio is exp(0) = 1, so the clipped surrogate's gradient is
    // -mean(A * grad log pi), VPG's, and the value loss is VPG's full-batch loss. So PPO
    // lands where VPG with one value step does; a second step of either network would not.
    let advantages = [0.7, -1.3, 2.1, -0.4];
    let b = batch(&advantages);
    let full = Ppo {
        epochs: 1,
        minibatch_size: 4,
        clip_epsilon: 0.2,
    };
    let plan = full.plan(4, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
    assert_eq!(plan.orders.len(), 1, "one epoch");
    let mut ppo_agent = agent(7);
    let ppo_stats = full
        .update(
            &mut ppo_agent,
            &b,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
    let mut vpg_agent = agent(7);
    let vpg_stats = Vpg { value_steps: 1 }
        .update(
            &mut vpg_agent,
            &b,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
    assert_close(&actor_output(&ppo_agent), &actor_output(&vpg_agent), 1e-6);
    assert_close(&critic_output(&ppo_agent), &critic_output(&vpg_agent), 1e-6);
    assert!((ppo_stats.policy_grad_norm - vpg_stats.policy_grad_norm).abs() < 1e-5);
    assert!((ppo_stats.value_grad_norm - vpg_stats.value_grad_norm).abs() < 1e-5);
    assert_eq!(ppo_stats.value_loss_before, vpg_stats.value_loss_before);
    assert_eq!(ppo_stats.clip_fraction, Some(0.0));
    // Two epochs take two steps each, and land elsewhere.
    let mut twice = agent(7);
    Ppo { epochs: 2, ..full }
        .update(
            &mut twice,
            &b,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
    assert!(actor_output(&twice) != actor_output(&ppo_agent));
    assert!(critic_output(&twice) != critic_output(&ppo_agent));
}

/// The actor's and the critic's steps on the own gradients (counted per thread) while
/// `algo` updates a Gaussian agent on flex once.
fn own_steps_of_an_update(algo: &impl PolicyUpdate) -> (usize, usize) {
    let count = || {
        (
            crate::flex::policy_grad::OWN_STEPS.with(|c| c.get()),
            crate::flex::value_grad::OWN_STEPS.with(|c| c.get()),
        )
    };
    let (actor_before, critic_before) = count();
    algo.update(
        &mut agent(7),
        &batch(&[0.7, -1.3, 2.1, -0.4]),
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
    )
    .unwrap();
    let (actor_after, critic_after) = count();
    (actor_after - actor_before, critic_after - critic_before)
}

/// On flex, every one of PPO's minibatch steps of a Gaussian policy takes the own gradients
/// (`flex::policy_grad::clipped_surrogate_and_grads`, `flex::value_grad::value_loss_and_grads`), on the minibatches as the
/// update makes them; the results are the autodiff path's bits, so only this shows it.
#[test]
fn ppo_minibatch_steps_take_the_own_gradients_on_flex() {
    let ppo = Ppo {
        epochs: 3,
        minibatch_size: 2,
        clip_epsilon: 0.2,
    };
    // 3 epochs of 2 minibatches each, for the actor and for the critic.
    assert_eq!(
        own_steps_of_an_update(&ppo),
        (6, 6),
        "(actor, critic) own-gradient steps"
    );
}

/// On flex, VPG's policy step of a Gaussian policy takes the own gradient
/// (`flex::policy_grad::vanilla_pg_and_grads`) and each of its value steps `flex::value_grad::value_loss_and_grads`.
#[test]
fn vpg_steps_take_the_own_gradients_on_flex() {
    let vpg = Vpg { value_steps: 4 };
    assert_eq!(
        own_steps_of_an_update(&vpg),
        (1, 4),
        "(actor, critic) own-gradient steps"
    );
}
