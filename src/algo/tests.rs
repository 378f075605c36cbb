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
        PolicyOutput::Categorical { .. } => unreachable!(),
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
