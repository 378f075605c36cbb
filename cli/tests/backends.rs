//! Other Burn backends through the same code path: ndarray learns CartPole as flex does; wgpu
//! (on Mesa's software Vulkan driver when there is no GPU) trains, repeats itself bit for bit,
//! and its checkpoints evaluate on flex with the same actions.
//!
//! Each test needs its cargo feature (`--features ndarray,wgpu`; `scripts/test.sh` builds
//! them). The wgpu tests print `SKIPPED` with the reason when the machine has no Vulkan
//! adapter (`apt-get install mesa-vulkan-drivers` gives one).
#![allow(unused)]

#[path = "../../tests/support/skip.rs"]
mod skip;

#[path = "../../tests/common/mod.rs"]
mod common;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use critic::TrainConfig;
use critic::device::DeviceSpec;

/// The rows of `progress.csv` without the timing columns.
fn rows(run: &Path) -> Vec<String> {
    critic::run::progress::comparable_rows(&run.join("progress.csv")).unwrap()
}

#[test]
fn a_build_without_a_backend_refuses_it_by_name() {
    let c = TrainConfig {
        device: DeviceSpec::Cuda(0),
        ..TrainConfig::default()
    };
    if !cfg!(feature = "cuda") {
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("built without the `cuda` feature; rebuild with `--features cuda`"),
            "{err}"
        );
    }
    let text = TrainConfig {
        device: DeviceSpec::parse("wgpu:cpu").unwrap(),
        ..TrainConfig::default()
    }
    .to_toml();
    assert!(text.contains("device = \"wgpu:cpu\""), "{text}");
}

#[cfg(feature = "ndarray")]
#[test]
fn ndarray_vpg_50_balances_cartpole_like_flex() {
    let mut config = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    config.device = DeviceSpec::NdArray;
    let (recent, eval) = common::train(config);
    // The threshold of tests/learning.rs's flex test.
    assert!(
        recent >= 475.0 && eval >= 475.0,
        "recent return {recent}, eval {eval}"
    );
}

#[cfg(feature = "wgpu")]
mod wgpu {
    use super::*;
    use critic::device::WgpuAdapter;
    use critic::{ActMode, TrainedPolicy};
    use rand::SeedableRng;

    const WGPU: DeviceSpec = DeviceSpec::Wgpu(WgpuAdapter::Cpu);

    /// Whether the machine has a Vulkan driver (an ICD file), judged apart from critic; prints
    /// why not. Where one is installed, the wgpu device must open: no skip.
    fn available(test: &str) -> bool {
        let icds = std::fs::read_dir("/usr/share/vulkan/icd.d")
            .map(|d| d.flatten().count())
            .unwrap_or(0);
        if icds == 0 {
            super::skip::skipped(
                "vulkan",
                test,
                "no Vulkan driver installed (apt-get install mesa-vulkan-drivers)",
            );
            return false;
        }
        WGPU.open()
            .expect("a Vulkan driver is installed, so wgpu:cpu must open");
        true
    }

    fn short(env: &str) -> TrainConfig {
        let mut c = TrainConfig::preset("vpg", env).unwrap();
        c.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 5 });
        c.num_envs = 4;
        c.num_steps = 32;
        c.total_steps = 3 * c.batch_size() as u64;
        c.eval_every = c.total_steps;
        c.eval_episodes = 1;
        c.device = WGPU;
        c
    }

    #[test]
    fn a_wgpu_device_that_is_not_there_is_refused_at_start_up() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_critic"))
            .args(["--device", "wgpu:7", "--env", "CartPole-v1", "--out"])
            .arg(&run)
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(
            err.contains("device `wgpu:7` is not available on this machine")
                && err.contains("mesa-vulkan-drivers")
                && !err.contains("panicked")
                && !err.contains("RecvError"),
            "{err}"
        );
        assert!(!run.exists(), "a run folder was left behind");
    }

    #[test]
    fn wgpu_trains_and_repeats_itself_bit_for_bit() {
        if !available("wgpu_trains_and_repeats_itself_bit_for_bit") {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let config = short("CartPole-v1");
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        for out in [&a, &b] {
            let s = critic::run(&config, out, &AtomicBool::new(false), |_, _| {}).unwrap();
            assert_eq!(s.iterations, 3);
        }
        assert_eq!(rows(&a), rows(&b), "two wgpu runs with one seed differ");
        assert_eq!(rows(&a).len(), 4);
    }

    #[test]
    fn a_wgpu_checkpoint_acts_the_same_on_flex() {
        if !available("a_wgpu_checkpoint_acts_the_same_on_flex") {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        critic::run(
            &short("Pendulum-v1"),
            &run,
            &AtomicBool::new(false),
            |_, _| {},
        )
        .unwrap();
        let on_wgpu = TrainedPolicy::load(&run, &WGPU.open().unwrap()).unwrap();
        let on_flex = TrainedPolicy::load(&run, &DeviceSpec::Flex.device().unwrap()).unwrap();
        let mut env = critic::envs::make("Pendulum-v1").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        for seed in 0..5 {
            let obs = env.reset(Some(seed)).unwrap().obs;
            let (a, b) = (
                on_wgpu.act(&obs, ActMode::Deterministic, &mut rng).unwrap(),
                on_flex.act(&obs, ActMode::Deterministic, &mut rng).unwrap(),
            );
            match (a, b) {
                (critic::envs::Action::Box(a), critic::envs::Action::Box(b)) => {
                    for (x, y) in a.iter().zip(&b) {
                        assert!((x - y).abs() < 1e-4, "wgpu {x} vs flex {y}");
                    }
                }
                other => panic!("Pendulum acts in a Box: {other:?}"),
            }
            let (v, w) = (on_wgpu.value(&obs).unwrap(), on_flex.value(&obs).unwrap());
            assert!((v - w).abs() < 1e-4 * v.abs().max(1.0), "values {v} vs {w}");
        }
        // The CLI evaluates the wgpu run on flex.
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_critic"))
            .args([
                "--evaluate",
                run.to_str().unwrap(),
                "--device",
                "flex",
                "--episodes",
                "1",
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// Trains 3 short VPG iterations of CartPole on `device`, handed to the builder; returns the
/// iterations' stats without their timings, and what the config recorded.
fn on_given_device(
    device: critic::burn::tensor::Device,
    spec: DeviceSpec,
) -> (Vec<String>, DeviceSpec) {
    let mut c = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    c.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 5 });
    c.num_envs = 4;
    c.num_steps = 32;
    c.total_steps = 3 * c.batch_size() as u64;
    c.eval_every = 0;
    let mut by_name = c.clone();
    by_name.device = spec;
    let mut given = critic::Trainer::builder(c)
        .device(device.clone())
        .build()
        .unwrap();
    assert!(*given.device() == device);
    let recorded = given.config().device;
    let mut named = critic::Trainer::new(by_name).unwrap();
    let mut rows = Vec::new();
    for _ in 0..3 {
        let (a, b) = (given.iteration().unwrap(), named.iteration().unwrap());
        assert_eq!(
            a.update, b.update,
            "{spec}: the given device computes what the named one does"
        );
        rows.push(format!("{:?}", a.update));
    }
    (rows, recorded)
}

#[test]
fn a_device_the_program_makes_trains_as_its_name_does() {
    use critic::burn::tensor::Device;
    let (_, spec) = on_given_device(Device::flex().autodiff(), DeviceSpec::Flex);
    assert_eq!(
        spec,
        DeviceSpec::Flex,
        "an autodiff device is recorded by its plain name"
    );
    #[cfg(feature = "ndarray")]
    {
        #[allow(deprecated)]
        let (_, spec) = on_given_device(Device::ndarray(), DeviceSpec::NdArray);
        assert_eq!(spec, DeviceSpec::NdArray);
    }
    #[cfg(feature = "wgpu")]
    {
        let icds = std::fs::read_dir("/usr/share/vulkan/icd.d")
            .map(|d| d.flatten().count())
            .unwrap_or(0);
        if icds == 0 {
            skip::skipped(
                "vulkan",
                "a_device_the_program_makes_trains_as_its_name_does (wgpu)",
                "no Vulkan driver installed (apt-get install mesa-vulkan-drivers)",
            );
            return;
        }
        let wgpu = DeviceSpec::Wgpu(critic::device::WgpuAdapter::Cpu);
        let (_, spec) = on_given_device(Device::wgpu(critic::burn::tensor::DeviceKind::Cpu), wgpu);
        assert_eq!(spec, wgpu);
    }
}
