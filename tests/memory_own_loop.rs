//! Memory stays flat in a training loop of your own: one driven by [`Trainer::collect`] and
//! [`Trainer::update`], and one that calls an update rule's halves (`update_actor`,
//! `update_critic`) on an agent of its own, with no `release_graph` anywhere in the loop.
//! Each half frees what its steps left in Burn's autodiff graph (see
//! `critic::nn::release_graph`); before they did, the second loop grew by about 3 MB per PPO
//! iteration of this config.
//!
//! One test in this file, so that no other test's allocations share the process it measures.

use critic::PolicyUpdate;
use critic::algo::{Agent, Batch, UpdatePlan};
use critic::memory::{mib, resident_bytes};
use critic::{Algo, TrainConfig, Trainer};

/// Iterations before the first sample (allocator pools, thread stacks, caches warm up).
const WARM_UP: u64 = 40;
/// Iterations between the two samples.
const MEASURED: u64 = 200;
/// The most resident memory may grow between the samples (as in tests/memory.rs).
const BOUND_MIB: f64 = 24.0;

fn config(overlap: bool) -> TrainConfig {
    let mut config = TrainConfig::preset("ppo", "Pendulum-v1").unwrap();
    config.num_envs = 4;
    config.num_steps = 128;
    config.total_steps = (WARM_UP + MEASURED + 1) * 512;
    config.eval_every = 0;
    config.overlap = overlap;
    config.env_threads = 1;
    config
}

/// Resident MiB after `WARM_UP` calls of `step`, and the growth over `MEASURED` more.
fn growth(mut step: impl FnMut()) -> (f64, f64) {
    for _ in 0..WARM_UP {
        step();
    }
    let before = resident_bytes().expect("Linux tells resident memory");
    for _ in 0..MEASURED {
        step();
    }
    let after = resident_bytes().unwrap();
    (mib(before), mib(after) - mib(before))
}

fn check(what: &str, (at, grew): (f64, f64)) {
    eprintln!("{what}: {at:.1} MiB after warm-up, grew {grew:.1} MiB");
    assert!(
        grew < BOUND_MIB,
        "{what}: resident memory grew by {grew:.1} MiB over {MEASURED} iterations (from \
         {at:.1} MiB); the bound is {BOUND_MIB} MiB"
    );
}

#[cfg(target_os = "linux")]
#[test]
fn a_loop_of_your_own_keeps_memory_flat() {
    for overlap in [false, true] {
        let config = config(overlap);
        let envs = critic::envs::make_vec(&config.env, config.num_envs).unwrap();
        let mut trainer = Trainer::builder(config).envs(envs).build().unwrap();
        check(
            &format!("collect and update by hand (overlap {overlap})"),
            growth(|| {
                let rollout = trainer.collect().unwrap();
                trainer.update(&rollout).unwrap();
            }),
        );
    }

    // The rule's halves on an agent of this loop's own, on one batch the trainer collected.
    let config = config(false);
    let rule = config.algo.clone();
    let envs = critic::envs::make_vec(&config.env, config.num_envs).unwrap();
    let mut trainer = Trainer::builder(config).envs(envs).build().unwrap();
    let rollout = trainer.collect().unwrap();
    let buffer = trainer.buffer();
    let device = trainer.device().clone().autodiff();
    // Zero advantages: the same batch again and again moves the policy nowhere (the steps and
    // what they leave in the graph are the same as with any other numbers).
    let advantages = vec![0.0; buffer.rewards.len()];
    let batch = Batch::new(
        &buffer.obs,
        &buffer.actions,
        &advantages,
        &buffer.rewards,
        &device,
    );
    let mut agent = Agent::new(
        trainer.agent().actor.clone(),
        trainer.agent().critic.clone(),
        3e-4,
        1e-3,
        1e-5,
        0.5,
    );
    let Algo::Ppo(ppo) = &rule else {
        panic!("the preset is PPO")
    };
    // Each epoch takes the batch in order.
    let plan = UpdatePlan {
        orders: vec![(0..batch.len as i64).collect(); ppo.epochs],
    };
    check(
        "PPO's halves by hand",
        growth(|| {
            let (mut actor, mut critic) = agent.split();
            rule.update_actor(&mut actor, &batch, &plan).unwrap();
            rule.update_critic(&mut critic, &batch, &plan).unwrap();
        }),
    );
    trainer.update(&rollout).unwrap();
}
