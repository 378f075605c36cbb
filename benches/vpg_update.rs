//! One VPG-50 update on a Hopper-sized batch: 2048 transitions, observations of 17 values,
//! actions of 6, `[64, 64]` tanh networks, on Burn's flex CPU backend.
//!
//! `cargo bench --bench vpg_update` reports:
//! - `value_step`: one full-batch critic step (loss, gradient, global clipping, Adam), as
//!   training takes it (`CriticLearner::value_step`: critic's own gradient on flex);
//! - `value_step_autodiff`: the same step with the gradient from `loss.backward()`;
//! - `value_steps_50`: the 50 value steps of one update;
//! - `policy_step`: the update's one policy step (loss, gradient, clipping, Adam, and the
//!   diagnostics' forward under the stepped policy);
//! - `update_k50`: a whole VPG-50 update (50 value steps, one policy step, diagnostics).
//! - `critic_forward`: the critic's forward pass alone, for the forward/backward split.

mod common;

use burn::module::Module;
use criterion::{Criterion, criterion_group, criterion_main};
use critic::algo::{Agent, Batch, PolicyUpdate, Vpg};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 2048;
const OBS: usize = 17;
const ACT: usize = 6;

fn setup() -> (Agent, Batch) {
    common::agent_and_batch(BATCH, OBS, ACT, 0)
}

fn bench(c: &mut Criterion) {
    // As the `critic` binary runs: heap-kept allocations, kernels on one thread.
    critic::flex::alloc::keep_large_allocations_in_heap();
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
    let plan = vpg.plan(BATCH, &mut rng);
    group.bench_function("policy_step", |b| {
        b.iter(|| {
            let (mut learner, _) = agent.split();
            vpg.update_actor(&mut learner, &batch, &plan).unwrap()
        })
    });
    group.bench_function("update_k50", |b| {
        b.iter(|| vpg.update(&mut agent, &batch, &mut rng).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
