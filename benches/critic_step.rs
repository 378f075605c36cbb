//! One critic step (value loss, gradient, global clipping, Adam) at PPO's minibatch of 64
//! (Hopper-sized: 11 observations, `[64, 64]` tanh), on flex:
//! through Burn's autodiff (`loss.backward()`) and through critic's own gradient
//! (`CriticLearner::value_step`, the same bits), each alone and on two threads at once (two
//! independent critics, as an overlapped PPO iteration steps its actor and critic). For the
//! full batch see `benches/vpg_update`.
//!
//! `cargo bench --bench critic_step` prints microseconds per step, medians of 5 runs.

use std::time::Instant;

use burn::tensor::Device;
use critic::algo::{Agent, Batch};
use critic::nn::{ActorConfig, CriticConfig};
use critic_envs::{BoxSpace, Space};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 11;

fn setup(batch: usize) -> (Agent, Batch) {
    let device = Device::flex().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let space = Space::Box(BoxSpace::uniform(-1.0, 1.0, 3));
    let actor = ActorConfig::default().init(OBS, &space, &mut rng, &device);
    let critic = CriticConfig::default().init(OBS, &mut rng, &device);
    let agent = Agent::new(actor, critic, 3e-4, 3e-4, 1e-8, 1.0);
    let mut uniform = |n: usize| {
        (0..n)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect::<Vec<_>>()
    };
    let obs = uniform(batch * OBS);
    let actions = uniform(batch * 3);
    let adv: Vec<f64> = uniform(batch).into_iter().map(f64::from).collect();
    let ret: Vec<f64> = uniform(batch)
        .into_iter()
        .map(|x| 10.0 * x as f64)
        .collect();
    (agent, Batch::new(&obs, &actions, &adv, &ret, &device))
}

/// Microseconds per step over `steps` steps, in a one-thread kernel pool as the trainer runs.
fn time(own_gradient: bool, batch: usize, steps: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let (mut agent, batch) = setup(batch);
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
    critic::alloc::keep_large_allocations_in_heap();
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
