//! Memory stays flat while training: the regression test of the leak in which every iteration
//! kept Burn autodiff graph nodes alive (about 11 MB per PPO iteration, 2 to 3 MB per VPG one,
//! so a 10M-step run was killed for lack of memory). See `critic::nn::release_graph`.
//!
//! One test in this file, so that no other test's allocations share the process it measures.

use critic::memory::{mib, resident_bytes};
use critic::{TrainConfig, Trainer};

/// Iterations before the first sample (allocator pools, thread stacks, caches warm up).
const WARM_UP: u64 = 40;
/// Iterations between the two samples.
const MEASURED: u64 = 200;
/// The most resident memory may grow between the samples. Before the fix PPO grew by about
/// 3 MB and VPG-50 by about 1 MB per iteration of this config, so 200 iterations grew by
/// hundreds of MB.
const BOUND_MIB: f64 = 24.0;

fn growth(algo: &str, overlap: bool) -> (f64, f64) {
    let mut config = TrainConfig::preset(algo, "Pendulum-v1").unwrap();
    config.num_envs = 4;
    config.num_steps = 128;
    config.total_steps = (WARM_UP + MEASURED) * 512;
    config.eval_every = 0;
    config.overlap = overlap;
    config.env_threads = 1;
    let envs = critic::envs::make_vec(&config.env, config.num_envs).unwrap();
    let mut trainer = Trainer::builder(config).envs(envs).build().unwrap();
    for _ in 0..WARM_UP {
        trainer.iteration().unwrap();
    }
    let before = resident_bytes().expect("Linux tells resident memory");
    for _ in 0..MEASURED {
        trainer.iteration().unwrap();
    }
    let after = resident_bytes().unwrap();
    (mib(before), mib(after) - mib(before))
}

#[cfg(target_os = "linux")]
#[test]
fn resident_memory_stays_flat_over_hundreds_of_iterations() {
    for (algo, overlap) in [("ppo", true), ("vpg", false)] {
        let (at, grew) = growth(algo, overlap);
        eprintln!("{algo} (overlap {overlap}): {at:.1} MiB after warm-up, grew {grew:.1} MiB");
        assert!(
            grew < BOUND_MIB,
            "{algo}: resident memory grew by {grew:.1} MiB over {MEASURED} iterations \
             (from {at:.1} MiB); the bound is {BOUND_MIB} MiB"
        );
    }
}
