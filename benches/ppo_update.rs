//! PPO's update at the paper's settings (a batch of 2048, 10 epochs of 32 minibatches of 64;
//! Hopper-sized: 11 observations, 3 actions, `[64, 64]` tanh), on flex: the actor's 320
//! minibatch steps and the critic's 320, each alone and both at once on two threads, as the
//! overlapped iteration runs them.
//!
//! `cargo bench --bench ppo_update` prints milliseconds per half, medians of 5 runs.

mod common;

use std::time::Instant;

use critic::algo::{PolicyUpdate, Ppo};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const OBS: usize = 11;
const ACT: usize = 3;
const BATCH: usize = 2048;

/// Milliseconds for the actor's half (`actor`) or the critic's, in a one-thread kernel pool
/// as the trainer runs them.
fn time(actor: bool) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let (mut agent, batch) = common::agent_and_batch(BATCH, OBS, ACT, 1);
        let ppo = Ppo::default();
        let plan = ppo.plan(BATCH, &mut ChaCha8Rng::seed_from_u64(2));
        let (mut a, mut c) = agent.split();
        let start = Instant::now();
        if actor {
            ppo.update_actor(&mut a, &batch, &plan).unwrap();
        } else {
            ppo.update_critic(&mut c, &batch, &plan).unwrap();
        }
        start.elapsed().as_secs_f64() * 1e3
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    critic::flex::alloc::keep_large_allocations_in_heap();
    let runs = 5;
    let alone = |actor| median((0..runs).map(|_| time(actor)).collect());
    let (actor, critic) = (alone(true), alone(false));
    let pairs: Vec<(f64, f64)> = (0..runs)
        .map(|_| {
            std::thread::scope(|s| {
                let other = s.spawn(|| time(false));
                (time(true), other.join().unwrap())
            })
        })
        .collect();
    let actor_pair = median(pairs.iter().map(|p| p.0).collect());
    let critic_pair = median(pairs.iter().map(|p| p.1).collect());
    println!("| PPO update half | alone (ms) | both at once (ms) |");
    println!("|---|---:|---:|");
    println!("| actor, 320 minibatch steps | {actor:.1} | {actor_pair:.1} |");
    println!("| critic, 320 minibatch steps | {critic:.1} | {critic_pair:.1} |");
}
