//! One VPG-50 update on a Hopper-sized batch: 2048 transitions, observations of 17 values,
//! actions of 6, `[64, 64]` tanh networks, on Burn's flex CPU backend.
//!
//! `cargo bench --bench vpg_update` reports:
//! - `value_step`: one full-batch critic step (loss, gradient, global clipping, Adam), as
//!   training takes it (`CriticLearner::value_step`: critic's own gradient on flex);
//! - `value_step_autodiff`: the same step with the gradient from `loss.backward()`;
//! - `value_steps_50`: the 50 value steps of one update;
//! - `update_k50`: a whole VPG-50 update (50 value steps, one policy step, diagnostics).
//! - `critic_forward`: the critic's forward pass alone, for the forward/backward split.

use burn::module::Module;
use burn::tensor::Device;
use criterion::{Criterion, criterion_group, criterion_main};
use critic::algo::{Agent, Batch, PolicyUpdate, Vpg};
use critic::nn::{ActorConfig, CriticConfig};
use critic_envs::{BoxSpace, Space};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 2048;
const OBS: usize = 17;
const ACT: usize = 6;

fn setup() -> (Agent, Batch) {
    let device = Device::flex().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let space = Space::Box(BoxSpace::uniform(-1.0, 1.0, ACT));
    let actor = ActorConfig::default().init(OBS, &space, &mut rng, &device);
    let critic = CriticConfig::default().init(OBS, &mut rng, &device);
    let agent = Agent::new(actor, critic, 3e-4, 3e-4, 1e-8, 1.0);
    let mut uniform = |n: usize| {
        (0..n)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect::<Vec<_>>()
    };
    let obs = uniform(BATCH * OBS);
    let actions = uniform(BATCH * ACT);
    let adv: Vec<f64> = uniform(BATCH).into_iter().map(f64::from).collect();
    let ret: Vec<f64> = uniform(BATCH)
        .into_iter()
        .map(|x| 10.0 * x as f64)
        .collect();
    (agent, Batch::new(&obs, &actions, &adv, &ret, &device))
}

fn bench(c: &mut Criterion) {
    // As the `critic` binary runs: heap-kept allocations, kernels on one thread.
    critic::alloc::keep_large_allocations_in_heap();
    // The trainer runs in a pool of `cpu_threads`; criterion is not Send, so set the global one.
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()
        .unwrap();
    let (mut agent, batch) = setup();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut group = c.benchmark_group("vpg_update");
    group.sample_size(10);
    group.bench_function("critic_forward", |b| {
        let critic = agent.critic.valid();
        let obs = batch.obs.clone().inner();
        b.iter(|| critic::tensor::to_f32s(critic.forward(obs.clone())))
    });
    group.bench_function("value_step", |b| {
        b.iter(|| {
            let (_, mut learner) = agent.split();
            learner
                .value_step(batch.obs.clone(), batch.returns.clone(), String::new)
                .unwrap()
        })
    });
    group.bench_function("value_step_autodiff", |b| {
        b.iter(|| {
            let loss = agent.value_loss(batch.obs.clone(), batch.returns.clone());
            let mut grads = loss.backward();
            agent.step_critic(&mut grads, String::new).unwrap()
        })
    });
    group.bench_function("value_steps_50", |b| {
        b.iter(|| {
            let (_, mut learner) = agent.split();
            for _ in 0..50 {
                learner
                    .value_step(batch.obs.clone(), batch.returns.clone(), String::new)
                    .unwrap();
            }
        })
    });
    let vpg = Vpg { value_steps: 50 };
    group.bench_function("update_k50", |b| {
        b.iter(|| vpg.update(&mut agent, &batch, &mut rng).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
