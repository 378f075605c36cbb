//! Learning is verified, not assumed: VPG-50 and PPO train the pure-Rust envs (and native
//! Hopper) from their presets (`configs/`) and must reach a return threshold.
//!
//! A seed's path depends on the CPU's rounding (docs/checkpoints.md, "Across machines"), so a
//! test never rests on one seed: each trains seeds 1 to 3 (1 to 5 for VPG-50 on Pendulum, which
//! the suite runs only with `--ignored`) and
//! asserts the **median** over them, with thresholds below the worst of 10 seeds measured on the
//! reference machine (CONTRIBUTING.md has the distributions). To measure a setting again,
//! `CRITIC_LEARNING_SEEDS=1-10 cargo test --release --test learning -- --nocapture` prints
//! each seed's result.
//!
//! Thresholds: CartPole-v1's maximum is 500; Pendulum-v1's random policy scores about -1200
//! to -1500 and a good one about -150 to -200. Acrobot-v1 gives -500 when it never swings up;
//! Gymnasium counts -100 as solved.

mod common;

use common::{SeedResults, over_seeds};
use critic::TrainConfig;

/// The seeds a learning test trains.
const SEEDS: [u64; 3] = [1, 2, 3];
/// The seeds of the most seed-sensitive setting (VPG-50 on Pendulum).
const FIVE_SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
/// VPG-50's budget on Pendulum: three times the preset's 200k, which too many seeds need.
const PENDULUM_VPG_STEPS: u64 = 600_000;

/// Trains the preset for `algo` on `env` (with `total_steps` when given) over `seeds`.
fn train_preset(
    name: &'static str,
    (algo, env): (&str, &str),
    total_steps: Option<u64>,
    seeds: &[u64],
) -> SeedResults {
    over_seeds(name, seeds, |seed| {
        let mut config = TrainConfig::preset(algo, env).unwrap();
        config.seed = seed;
        if let Some(steps) = total_steps {
            config.total_steps = steps;
        }
        common::train(config)
    })
}

#[test]
fn vpg_50_balances_cartpole() {
    train_preset(
        "vpg_50_balances_cartpole",
        ("vpg", "CartPole-v1"),
        None,
        &SEEDS,
    )
    .assert_medians(450.0, 450.0);
}

#[test]
fn ppo_balances_cartpole() {
    train_preset(
        "ppo_balances_cartpole",
        ("ppo", "CartPole-v1"),
        None,
        &SEEDS,
    )
    .assert_medians(350.0, 400.0);
}

/// The most seed-sensitive setting. At the preset's 200k steps, 4 of seeds 1 to 10 are still near
/// -1200 (training -645 to -1198); at 600k, 9 of 10 train at -417 or better. The deterministic
/// evaluation swings between checkpoints of the same seed (seed 7: -290 at 400k, -1001 at 600k),
/// so the median is over five seeds and its evaluation threshold only tells a policy that learnt
/// from one that never did.
///
/// Its 3M env steps take about 400 s of one core, as much as the rest of this file together, so
/// the suite leaves it out: VPG-50's continuous-control learning is checked there on native
/// Hopper (above) and, with networks of one's own, on Pendulum (tests/custom_parts.rs). Run it
/// with `-- --ignored vpg_50_swings_up_pendulum`.
#[test]
#[ignore = "3M env steps (about 400 s): run with --ignored; CONTRIBUTING.md has why"]
fn vpg_50_swings_up_pendulum() {
    train_preset(
        "vpg_50_swings_up_pendulum",
        ("vpg", "Pendulum-v1"),
        Some(PENDULUM_VPG_STEPS),
        &FIVE_SEEDS,
    )
    .assert_medians(-600.0, -1100.0);
}

#[test]
fn ppo_swings_up_pendulum() {
    train_preset(
        "ppo_swings_up_pendulum",
        ("ppo", "Pendulum-v1"),
        None,
        &SEEDS,
    )
    .assert_medians(-550.0, -750.0);
}

#[test]
fn ppo_swings_up_acrobot() {
    train_preset("ppo_swings_up_acrobot", ("ppo", "Acrobot-v1"), None, &SEEDS)
        .assert_medians(-200.0, -400.0);
}

/// VPG-50 on the native MuJoCo Hopper-v5, the preset's settings, 200k steps (about 30 s a seed
/// on the 2-core machine). The mean training return climbs from about 20 in the first
/// iterations; a policy that never learns stays near 20 to 100.
#[cfg(feature = "mujoco")]
#[test]
fn vpg_50_starts_hopping_on_native_hopper() {
    train_preset(
        "vpg_50_starts_hopping_on_native_hopper",
        ("vpg", "Hopper"),
        Some(204_800),
        &SEEDS,
    )
    .assert_medians(200.0, 200.0);
}
