//! `critic bench`: where the time of a training iteration goes, for one env and algorithm.
//!
//! Measures, in alternating rounds (so a slow moment of the machine hits every line alike),
//! and reports medians:
//! - raw env stepping with uniform random actions: the native env, the Gymnasium adapter
//!   (`gym:ID`), and a plain Python loop over `gymnasium.make(ID)` envs in the venv's own
//!   interpreter;
//! - the rollout with the policy, the update, and the whole iteration, from the trainer's own
//!   timings of real iterations;
//! - the bound the core-seconds imply: all cores busy with env physics, policy forwards and
//!   the update, with nothing idle.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Parser;
use critic::TrainConfig;
use critic::envs::{Action, EnvKind, Space, VecEnv};
use critic::train::Trainer;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Measure env stepping, rollout, update and end-to-end training speed (steps per second).
#[derive(Parser, Debug)]
#[command(name = "critic bench")]
pub struct BenchArgs {
    /// Env to measure (a MuJoCo task measures its native env and the Gymnasium adapter).
    #[arg(long, default_value = "Hopper")]
    env: String,
    /// Algorithm of the training lines.
    #[arg(long, default_value = "vpg", value_parser = ["vpg", "ppo"])]
    algo: String,
    /// VPG's value steps per iteration.
    #[arg(long, default_value_t = 50)]
    value_steps: u64,
    /// Rounds; each measures every line once, and the table shows medians.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=100))]
    rounds: u64,
    /// Training iterations per round (after one warm-up iteration).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..=1000))]
    iterations: u64,
    /// Batches of raw env steps per round (one batch: num_envs x num_steps steps).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=1000))]
    env_batches: u64,
    /// Env threads of the training lines (config key `env_threads`; 0: one per core).
    #[arg(long, default_value_t = 0)]
    env_threads: usize,
    /// Overlap the critic's update with the next rollout in the training lines.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    overlap: bool,
    /// Skip the lines that need Python (the adapter and the Python loop).
    #[arg(long)]
    no_python: bool,
    /// The Python venv (default: as for training).
    #[arg(long, value_name = "PATH")]
    python_venv: Option<std::path::PathBuf>,
}

/// One table line's samples, one per round.
struct Line {
    name: String,
    /// Env steps per second, per round.
    rates: Vec<f64>,
}

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Uniform random actions inside the action space, one per env.
fn random_actions(space: &Space, n: usize, rng: &mut ChaCha8Rng) -> Vec<Action> {
    (0..n)
        .map(|_| match space {
            Space::Discrete(k) => Action::Discrete(rng.random_range(0..*k)),
            Space::Box(b) => Action::Box(
                b.low
                    .iter()
                    .zip(&b.high)
                    .map(|(lo, hi)| {
                        let (lo, hi) = (lo.max(-1e3), hi.min(1e3));
                        lo + (hi - lo) * rng.random::<f64>()
                    })
                    .collect(),
            ),
        })
        .collect()
}

/// Steps per second of `steps` vector steps of `envs` with random actions.
fn raw_rate(envs: &mut VecEnv, vector_steps: usize, rng: &mut ChaCha8Rng) -> Result<f64> {
    let space = envs.action_space().clone();
    let n = envs.num_envs();
    let actions: Vec<Vec<Action>> = (0..vector_steps)
        .map(|_| random_actions(&space, n, rng))
        .collect();
    let start = Instant::now();
    for a in &actions {
        envs.step(a)?;
    }
    Ok((vector_steps * n) as f64 / start.elapsed().as_secs_f64())
}

/// The plain Python loop: `n` `gymnasium.make(id)` envs stepped one after another with
/// `action_space.sample()`, reset when done; prints its steps per second.
const PYTHON_LOOP: &str = r#"
import sys, time
import gymnasium as gym
env_id, n, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
envs = [gym.make(env_id) for _ in range(n)]
for i, e in enumerate(envs):
    e.reset(seed=i)
    e.action_space.seed(i)
def run(k):
    for _ in range(k):
        for e in envs:
            _, _, term, trunc, _ = e.step(e.action_space.sample())
            if term or trunc:
                e.reset()
run(max(1, steps // 10))
t = time.perf_counter()
run(steps)
print(n * steps / (time.perf_counter() - t))
"#;

/// MuJoCo's timer callback, which stepping Gymnasium's MuJoCo envs leaves set in this process
/// (`critic::envs::mujoco::TimerCallback`): kept out while the lines that run natively run, as
/// in a training process on native envs (which never starts Python), and put back in for the
/// adapter's line.
struct PythonTimer {
    #[cfg(feature = "mujoco")]
    saved: Option<critic::envs::mujoco::TimerCallback>,
    /// Whether the callback was set when it was first taken out, before any line.
    #[cfg(feature = "mujoco")]
    set_before_lines: bool,
}

impl PythonTimer {
    /// Takes the callback out (once the adapter's envs are made and reset).
    fn take_out() -> Self {
        // SAFETY: no env steps between the bench's lines.
        #[cfg(feature = "mujoco")]
        let saved = unsafe { critic::envs::mujoco::TimerCallback::take() };
        Self {
            #[cfg(feature = "mujoco")]
            set_before_lines: saved.was_set(),
            #[cfg(feature = "mujoco")]
            saved: Some(saved),
        }
    }

    /// Whether a callback was set (by the adapter's envs) and was kept out before the first
    /// line and after each of the adapter's.
    fn kept_out(&self) -> bool {
        #[cfg(feature = "mujoco")]
        let kept = self.set_before_lines && self.saved.as_ref().is_some_and(|t| t.was_set());
        #[cfg(not(feature = "mujoco"))]
        let kept = false;
        kept
    }

    /// Runs `f`, the adapter's line, with the callback in, then takes it out again.
    fn with_callback<T>(&mut self, f: impl FnOnce() -> T) -> T {
        #[cfg(feature = "mujoco")]
        if let Some(saved) = self.saved.take() {
            // SAFETY: no env steps between the bench's lines.
            unsafe { saved.restore() };
        }
        let out = f();
        #[cfg(feature = "mujoco")]
        {
            // SAFETY: as above.
            self.saved = Some(unsafe { critic::envs::mujoco::TimerCallback::take() });
        }
        out
    }
}

fn python_loop_rate(python: &std::path::Path, id: &str, n: usize, steps: usize) -> Result<f64> {
    let out = std::process::Command::new(python)
        .args(["-c", PYTHON_LOOP, id, &n.to_string(), &steps.to_string()])
        .output()
        .with_context(|| format!("cannot run {}", python.display()))?;
    if !out.status.success() {
        bail!(
            "the Python loop failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    text.trim()
        .parse()
        .with_context(|| format!("the Python loop printed {text:?}"))
}

/// The venv's interpreter, once Python and Gymnasium are checked.
#[cfg(feature = "gymnasium")]
fn venv_python(venv: Option<&std::path::Path>) -> Result<Option<std::path::PathBuf>> {
    let info = critic::envs::gymnasium::python_setup(venv)?;
    Ok(Some(info.venv.join("bin").join("python")))
}

/// Without the `gymnasium` feature there are no Python lines.
#[cfg(not(feature = "gymnasium"))]
fn venv_python(venv: Option<&std::path::Path>) -> Result<Option<std::path::PathBuf>> {
    if venv.is_some() {
        bail!("--python-venv needs the `gymnasium` feature, which is off in this build");
    }
    Ok(None)
}

/// Timings of `iterations` training iterations: rollout, update and wall seconds each.
struct Training {
    rollout: f64,
    update: f64,
    wall: f64,
}

fn train(trainer: &mut Trainer, iterations: u64) -> Result<Training> {
    let (mut rollout, mut update) = (0.0, 0.0);
    let start = Instant::now();
    for _ in 0..iterations {
        let stats = trainer.iteration()?;
        rollout += stats.rollout_seconds;
        update += stats.update_seconds;
    }
    Ok(Training {
        rollout,
        update,
        wall: start.elapsed().as_secs_f64(),
    })
}

/// `critic bench ...`: parses `args` (the words after `bench`) and prints the table.
pub fn main(args: impl IntoIterator<Item = std::ffi::OsString>) -> Result<()> {
    let args = BenchArgs::parse_from(
        std::iter::once(std::ffi::OsString::from("critic bench")).chain(args),
    );
    let algo_name = if args.algo == "vpg" {
        "vpg".to_string()
    } else {
        "ppo".to_string()
    };
    let mut config = TrainConfig::preset(&algo_name, &args.env)?;
    if let critic::Algo::Vpg(v) = &mut config.algo {
        v.value_steps = args.value_steps as usize;
    }
    config.eval_every = 0;
    config.env_threads = args.env_threads;
    config.overlap = args.overlap;
    config.total_steps = u64::MAX / 4;
    config.validate()?;
    let batch = config.batch_size();
    let (n, per_env) = (config.num_envs, config.num_steps);
    let id = critic::envs::resolve_id(&args.env);
    let kind = critic::envs::env_kind(&id);
    let task = critic::envs::task_id(&args.env);
    let cores = std::thread::available_parallelism().map_or(1, usize::from);

    if args.no_python && kind == EnvKind::Gymnasium {
        bail!(
            "`{id}` is not a native env (known: {}), and --no-python leaves out the Gymnasium adapter",
            critic::envs::known_env_ids().join(", ")
        );
    }
    let python = if args.no_python {
        None
    } else {
        venv_python(args.python_venv.as_deref())?
    };
    let mujoco_task = critic::envs::MUJOCO_SHORT_NAMES
        .iter()
        .any(|(_, full)| *full == task);

    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let vector_steps = per_env * args.env_batches as usize;
    let mut native = match kind {
        EnvKind::Gymnasium => None,
        _ => Some(critic::envs::make_vec(&task, n)?),
    };
    let mut native_threaded = match (kind, cores > 1) {
        (EnvKind::Gymnasium, _) | (_, false) => None,
        _ => {
            let mut envs = critic::envs::make_vec(&task, n)?;
            envs.set_threads(cores)?;
            Some(envs)
        }
    };
    let mut adapter = match (&python, mujoco_task || kind == EnvKind::Gymnasium) {
        (Some(_), true) => Some(critic::envs::make_vec(&format!("gym:{task}"), n)?),
        _ => None,
    };
    for envs in native
        .iter_mut()
        .chain(native_threaded.iter_mut())
        .chain(adapter.iter_mut())
    {
        envs.reset(1)?;
    }
    let mut python_timer = PythonTimer::take_out();
    // The sequential trainer (one env thread, no overlap) gives the clean split of an
    // iteration into rollout and update; the configured one the end-to-end speed.
    let sequential_config = TrainConfig {
        env_threads: 1,
        overlap: false,
        ..config.clone()
    };
    let mut sequential = Trainer::builder(sequential_config)
        .envs(critic::envs::make_vec(&config.env, n)?)
        .build()?;
    let mut trainer = Trainer::builder(config.clone())
        .envs(critic::envs::make_vec(&config.env, n)?)
        .build()?;
    eprintln!(
        "critic bench: {id} ({kind}), {} ({n} envs x {per_env} steps = {batch} per iteration, env_threads {}, overlap {}), {} rounds; warming up",
        config.algo.label(),
        config.env_threads,
        config.overlap,
        args.rounds
    );
    train(&mut sequential, 1)?;
    train(&mut trainer, 1)?;

    let mut native_line = Line {
        name: format!("raw env: {task} native, 1 thread"),
        rates: vec![],
    };
    let mut threaded_line = Line {
        name: format!("raw env: {task} native, {cores} threads"),
        rates: vec![],
    };
    let mut adapter_line = Line {
        name: format!("raw env: {task} Gymnasium adapter"),
        rates: vec![],
    };
    let mut python_line = Line {
        name: format!("raw env: plain Python loop ({n} envs)"),
        rates: vec![],
    };
    let mut rollout_line = Line {
        name: "rollout with the policy (1 env thread)".into(),
        rates: vec![],
    };
    let mut update_line = Line {
        name: "update".into(),
        rates: vec![],
    };
    let mut sequential_line = Line {
        name: "end to end, 1 env thread, no overlap".into(),
        rates: vec![],
    };
    let mut total_line = Line {
        name: format!(
            "end to end, env_threads {}, overlap {}",
            config.env_threads, config.overlap
        ),
        rates: vec![],
    };
    for round in 1..=args.rounds {
        if let Some(envs) = &mut native {
            native_line
                .rates
                .push(raw_rate(envs, vector_steps, &mut rng)?);
        }
        if let Some(envs) = &mut native_threaded {
            threaded_line
                .rates
                .push(raw_rate(envs, vector_steps, &mut rng)?);
        }
        if let Some(envs) = &mut adapter {
            let rate = python_timer.with_callback(|| raw_rate(envs, vector_steps, &mut rng))?;
            adapter_line.rates.push(rate);
        }
        if let Some(python) = &python
            && (mujoco_task || kind == EnvKind::Gymnasium)
        {
            python_line
                .rates
                .push(python_loop_rate(python, &task, n, vector_steps)?);
        }
        let steps = (batch as u64 * args.iterations) as f64;
        let t = train(&mut sequential, args.iterations)?;
        rollout_line.rates.push(steps / t.rollout);
        update_line.rates.push(steps / t.update);
        sequential_line.rates.push(steps / t.wall);
        let t = train(&mut trainer, args.iterations)?;
        total_line.rates.push(steps / t.wall);
        eprintln!("round {round} of {} done", args.rounds);
    }

    let lines = [
        &native_line,
        &threaded_line,
        &adapter_line,
        &python_line,
        &rollout_line,
        &update_line,
        &sequential_line,
        &total_line,
    ];
    println!(
        "\ncritic bench: {id} ({kind}), {}, {batch} steps per iteration, env_threads {}, overlap {}, medians of {} rounds, {cores} cores\n",
        config.algo.label(),
        config.env_threads,
        config.overlap,
        args.rounds
    );
    println!("| measurement | env steps/s | seconds per {batch} steps |");
    println!("|---|---:|---:|");
    for line in lines.iter().filter(|l| !l.rates.is_empty()) {
        let rate = median(&line.rates);
        println!(
            "| {} | {:.0} | {:.3} |",
            line.name,
            rate,
            batch as f64 / rate
        );
    }
    // Core-seconds per iteration: env physics (at the raw single-thread rate), the policy's
    // share of the rollout (the rest of it), and the update.
    let rollout_s = batch as f64 / median(&rollout_line.rates);
    let update_s = batch as f64 / median(&update_line.rates);
    let env_s = if native_line.rates.is_empty() {
        rollout_s
    } else {
        (batch as f64 / median(&native_line.rates)).min(rollout_s)
    };
    let policy_s = rollout_s - env_s;
    let core_s = env_s + policy_s + update_s;
    println!(
        "\ncore-seconds per iteration: env {env_s:.3}, policy forwards {policy_s:.3}, update {update_s:.3}; \
         bound with {cores} cores busy: {:.0} env steps/s (1 core: {:.0})",
        cores as f64 * batch as f64 / core_s,
        batch as f64 / core_s
    );
    if python_timer.kept_out() {
        println!("{TIMER_NOTE}");
    }
    Ok(())
}

/// What the bench says when the adapter's envs left MuJoCo's timer callback set.
const TIMER_NOTE: &str = "MuJoCo's timer callback, which the Gymnasium envs stepped through \
    Python leave set, was off for every line but the adapter's, as in a training run on native \
    envs (no Python)";
