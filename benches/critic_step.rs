//! One critic step (value loss, gradient, global clipping, Adam) at PPO's minibatch of 64
//! (Hopper-sized: 11 observations, `[64, 64]` tanh), on flex:
//! through Burn's autodiff (`loss.backward()`) and through critic's own gradient
//! (`CriticLearner::value_step`, the same bits), each alone and on two threads at once (two
//! independent critics, as an overlapped PPO iteration steps its actor and critic). For the
//! full batch see `benches/vpg_update`.
//!
//! `cargo bench --bench critic_step` prints microseconds per step, medians of 5 runs.

mod common;

use std::time::Instant;

const OBS: usize = 11;

/// Microseconds per step over `steps` steps, in a one-thread kernel pool as the trainer runs.
fn time(own_gradient: bool, batch: usize, steps: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let (mut agent, batch) = common::agent_and_batch(batch, OBS, 3, 1);
        let (_, mut learner) = agent.split();
        let start = Instant::now();
        for _ in 0..steps {
            if own_gradient {
                learner
                    .value_step(batch.obs.clone(), batch.returns.clone(), String::new)
                    .unwrap();
            } else {
                let loss = learner.value_loss(batch.obs.clone(), batch.returns.clone());
                let mut grads = loss.backward();
                learner.step(&mut grads, String::new).unwrap();
            }
        }
        start.elapsed().as_secs_f64() / steps as f64 * 1e6
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    critic::flex::alloc::keep_large_allocations_in_heap();
    println!("| critic step | batch | alone (us) | two threads at once (us) |");
    println!("|---|---:|---:|---:|");
    for batch in [64] {
        let steps = 2000;
        for (own, name) in [(false, "autodiff"), (true, "critic's own gradient")] {
            let alone = median((0..5).map(|_| time(own, batch, steps)).collect());
            let pair = median(
                (0..5)
                    .map(|_| {
                        std::thread::scope(|s| {
                            let other = s.spawn(|| time(own, batch, steps));
                            let mine = time(own, batch, steps);
                            (mine + other.join().unwrap()) / 2.0
                        })
                    })
                    .collect(),
            );
            println!("| {name} | {batch} | {alone:.0} | {pair:.0} |");
        }
    }
}
