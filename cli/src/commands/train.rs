//! `critic [OPTIONS]`: train a run, resume one (`--resume`), evaluate one (`--evaluate`), list
//! the envs (`--list-envs`) or print the resolved config (`--print-config`).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use critic::TrainConfig;
use critic::algo::{Algo, Vpg};
use critic::device::DeviceSpec;
use critic::run::create_fresh_run_dir;
use indicatif::{ProgressBar, ProgressStyle};

/// Train vanilla policy gradient with K value steps (VPG-K) or PPO.
///
/// Without --config, the preset for the algorithm and env is used (configs/ALGO/ENV.toml),
/// else the paper's defaults. Flags override the config.
///
/// Subcommands: `critic sweep --help` (a grid of runs over envs, algorithms, config values
/// and seeds), `critic plot --help` (the paper's figures and table from sweeps or runs),
/// `critic bench --help` (env, rollout, update and end-to-end speed).
#[derive(Parser, Debug)]
#[command(name = "critic", version, about)]
struct Cli {
    /// Algorithm.
    #[arg(long, value_enum)]
    algo: Option<AlgoName>,
    /// Full-batch value steps per iteration (VPG only; the paper's best are 50 to 100).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    value_steps: Option<u64>,
    /// Env: a native id (CartPole-v1, Pendulum-v1, ...), a Gymnasium id, or a MuJoCo short name.
    #[arg(long)]
    env: Option<String>,
    /// Run seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Env steps to train for.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    total_steps: Option<u64>,
    /// A TOML config file (unknown keys are errors; missing keys take the defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run folder (must not hold a run). Default: runs/ALGO-ENV-seedSEED (vpg50-Walker2d-v5-seed1).
    #[arg(long, conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its latest checkpoint (with --total-steps larger
    /// than the run's, extend it). Other flags must agree with the run's config.toml.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["evaluate", "print_config"])]
    resume: Option<PathBuf>,
    /// Backend to compute on: flex (default; or cpu), ndarray, wgpu, wgpu:cpu, wgpu:N, vulkan,
    /// vulkan:cpu, vulkan:N, cuda, cuda:N (all but flex need their cargo feature).
    #[arg(long, value_name = "DEVICE")]
    device: Option<String>,
    /// Threads the envs step on (0: one per core; 1: in the training thread). Only the speed
    /// changes, never the results, so a resume may change it.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(0..=critic::config::MAX_ENV_THREADS as u64))]
    env_threads: Option<u64>,
    /// Run the critic's steps while the next rollout is collected (default true). Only the
    /// speed changes, never the results, so a resume may change it.
    #[arg(long, value_name = "BOOL", action = clap::ArgAction::Set)]
    overlap: Option<bool>,
    /// The Python venv holding gymnasium[mujoco] (default: $CRITIC_VENV, $VIRTUAL_ENV, or a
    /// `.venv` in this folder or above it).
    #[arg(long, value_name = "PATH")]
    python_venv: Option<PathBuf>,
    /// Evaluate the policy saved in this run folder (deterministic episodes) and exit.
    #[arg(long, value_name = "RUN_DIR")]
    evaluate: Option<PathBuf>,
    /// With --evaluate: also record the first episode into this GIF file (offscreen).
    #[arg(long, value_name = "FILE.gif", requires = "evaluate")]
    record: Option<PathBuf>,
    /// With --record: render every N-th step (default 1 for pure-Rust envs, 4 for Gymnasium's).
    #[arg(long, value_name = "N", requires = "record", value_parser = clap::value_parser!(u64).range(1..=1000))]
    frame_skip: Option<u64>,
    /// With --record: shrink frames by this factor (default 1 for pure-Rust envs, 2 for
    /// Gymnasium's 480x480 MuJoCo pictures).
    #[arg(long, value_name = "N", requires = "record", value_parser = clap::value_parser!(u64).range(1..=16))]
    record_scale: Option<u64>,
    /// Episodes for --evaluate.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=critic::config::MAX_EVAL_EPISODES as u64))]
    episodes: u64,
    /// Print the resolved config as TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// List the known envs and exit.
    #[arg(long)]
    list_envs: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum AlgoName {
    Vpg,
    Ppo,
}

impl AlgoName {
    fn as_str(self) -> &'static str {
        match self {
            AlgoName::Vpg => "vpg",
            AlgoName::Ppo => "ppo",
        }
    }
}

/// The config the flags ask for: a file, the run's own config (with --resume) or a preset,
/// then the flags on top.
fn resolve(cli: &Cli) -> Result<TrainConfig> {
    let mut config = match (&cli.config, &cli.resume) {
        (Some(path), _) => TrainConfig::load(path)?,
        (None, Some(dir)) => {
            let path = dir.join(critic::run::checkpoint::CONFIG_FILE);
            if !path.is_file() {
                bail!(
                    "{} is not a run folder (it has no config.toml); --resume takes a folder a run was trained into",
                    dir.display()
                );
            }
            TrainConfig::load_complete(&path)?
        }
        (None, None) => {
            let algo = cli.algo.map_or("vpg", AlgoName::as_str);
            let env = cli.env.as_deref().unwrap_or("Pendulum-v1");
            TrainConfig::preset(algo, env)?
        }
    };
    if let Some(env) = &cli.env
        && critic::envs::resolve_id(env) != critic::envs::resolve_id(&config.env)
    {
        config.env = env.clone();
    }
    if let Some(algo) = cli.algo
        && algo.as_str() != config.algo.name()
    {
        if cli.resume.is_some() {
            bail!(
                "cannot resume: `algo.name` differs (the run has \"{}\", --algo asks for \"{}\"); config.toml is the run's identity, so start a new run (another --out) to change it",
                config.algo.name(),
                algo.as_str()
            );
        }
        config.algo = critic::config::default_algo(algo.as_str())?;
    }
    if let Some(k) = cli.value_steps {
        match &mut config.algo {
            Algo::Vpg(v) => {
                *v = Vpg {
                    value_steps: k as usize,
                }
            }
            Algo::Ppo(_) => bail!(
                "--value-steps applies to --algo vpg only; PPO's critic steps follow its epochs and minibatches"
            ),
            Algo::Custom(c) => bail!(
                "--value-steps applies to --algo vpg only, not to the update rule `{}`",
                c.name
            ),
        }
    }
    if let Some(seed) = cli.seed {
        config.seed = seed;
    }
    if let Some(steps) = cli.total_steps {
        config.total_steps = steps;
    }
    if let Some(threads) = cli.env_threads {
        config.env_threads = threads as usize;
    }
    if let Some(overlap) = cli.overlap {
        config.overlap = overlap;
    }
    if let Some(device) = &cli.device {
        config.device = DeviceSpec::parse(device).map_err(anyhow::Error::msg)?;
    }
    config.validate()?;
    Ok(config)
}

/// Set once a run is to stop at the next iteration's end with a checkpoint: by Ctrl-C or SIGHUP
/// (a second one of those exits at once), by SIGTERM, or by the sweep that started this run
/// (SIGTERM and the sweep's requests count once however often they come: a service manager,
/// `timeout` or a batch system may send them several times, and they are never a user's second
/// Ctrl-C).
static STOP: AtomicBool = AtomicBool::new(false);

/// The environment variable with which `critic sweep` gives a run it starts its own pid.
pub(crate) const SWEEP_PID_VAR: &str = "CRITIC_SWEEP_PID";

/// The signal a run started by `critic sweep` gets when the sweep dies (`PR_SET_PDEATHSIG`).
pub(crate) const SWEEP_GONE_SIGNAL: libc::c_int = libc::SIGUSR1;

/// The handler of the signals that are one stop request however often they come.
extern "C" fn on_stop_request(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Makes `signal` one stop request however often it comes ([`on_stop_request`]).
fn stop_once_on(signal: libc::c_int) {
    set_signal_handler(signal, on_stop_request);
}

/// Installs `handler` for `signal` (replacing ctrlc's, when called after it). `handler` must
/// only do what is async-signal-safe, such as storing to an atomic.
pub(crate) fn set_signal_handler(signal: libc::c_int, handler: extern "C" fn(libc::c_int)) {
    // SAFETY: a plain sigaction with an empty mask; the caller's handler is async-signal-safe.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = handler as *const () as usize;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(signal, &action, std::ptr::null_mut());
    }
}

/// How long a stop request waits for the iteration under way to end (and its checkpoint to be
/// saved) before the process leaves it, keeping the run's latest complete checkpoint.
const STOP_GRACE: std::time::Duration = std::time::Duration::from_secs(10);

/// Honours a stop request ([`STOP`]) within [`STOP_GRACE`] even when the iteration under way
/// is long (a long update or evaluation): past the grace, says so, marks the run `stopped` in
/// `status.json` (at its latest complete checkpoint, which the next `--resume` continues from)
/// and exits with status 130, as a stop does.
fn stop_within_grace_once_asked(run_dir: PathBuf) {
    std::thread::spawn(move || {
        while !STOP.load(Ordering::SeqCst) {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        std::thread::sleep(STOP_GRACE);
        let at = critic::run::read_status(&run_dir).map_or(0, |s| s.checkpoint_iteration);
        eprintln!(
            "\nthe iteration under way did not end within {} s of the stop request: leaving it; \
             {} keeps its latest complete checkpoint (iteration {at}); continue with `critic \
             --resume {}`",
            STOP_GRACE.as_secs(),
            run_dir.display(),
            run_dir.display()
        );
        mark_stopped(
            &run_dir,
            format!(
                "stopped during a long iteration, {} s after the stop request; the iterations \
                 after the checkpoint (iteration {at}) are trained again on resume",
                STOP_GRACE.as_secs()
            ),
        );
        std::process::exit(130);
    });
}

/// Marks the run in `run_dir` `stopped` in `status.json`, at its latest complete checkpoint
/// (which the next `--resume` continues from), with `note`, when it says `running`: a run that
/// leaves without saving is then not taken for a killed one (see `critic::run::was_killed`).
fn mark_stopped(run_dir: &std::path::Path, note: String) {
    let Some(mut status) =
        critic::run::read_status(run_dir).filter(|s| s.state == critic::run::RunState::Running)
    else {
        return;
    };
    status.state = critic::run::RunState::Stopped;
    status.notes.push(note);
    if let Ok(json) = serde_json::to_string_pretty(&status) {
        let _ = critic::run::checkpoint::write_durably(
            &run_dir.join(critic::run::STATUS_FILE),
            json.as_bytes(),
        );
    }
}

/// For a run started by `critic sweep` (locally or as a Slurm task): stop (with a checkpoint)
/// when the sweep asks or dies, however it dies (a kill -9 included). The sweep sends
/// [`SWEEP_GONE_SIGNAL`] for its first stop request and asks the kernel for it at its death,
/// so it may come more than once; if the sweep died before this handler was installed, the
/// parent pid tells. SIGINT keeps its meaning, a second one quits at once (the sweep forwards a
/// second Ctrl-C as SIGINT).
fn watch_for_the_sweeps_end() {
    let Some(sweep_pid) = std::env::var(SWEEP_PID_VAR)
        .ok()
        .and_then(|p| p.parse::<libc::pid_t>().ok())
    else {
        return;
    };
    stop_once_on(SWEEP_GONE_SIGNAL);
    // SAFETY: getppid has no preconditions.
    if unsafe { libc::getppid() } != sweep_pid {
        STOP.store(true, Ordering::SeqCst);
    }
}

/// `critic [OPTIONS]` with this process's arguments: trains, resumes or evaluates a run, lists
/// the envs, or prints the config.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    if cli.list_envs {
        for id in critic::envs::known_env_ids() {
            println!("{id}");
        }
        return Ok(());
    }
    if let Some(dir) = &cli.evaluate {
        return evaluate_run(dir, &cli);
    }
    let config = resolve(&cli)?;
    if cli.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    let env = match &cli.resume {
        Some(dir) => critic::run::resumed_env(dir, &config).unwrap_or(config.env.clone()),
        None => config.env.clone(),
    };
    start_python_if_needed(&env, cli.python_venv.as_deref())?;
    eprintln!(
        "env {}: {}",
        critic::envs::resolve_id(&env),
        critic::envs::env_kind(&env)
    );
    let out = match (&cli.resume, &cli.out) {
        (Some(dir), _) | (None, Some(dir)) => dir.clone(),
        (None, None) => create_fresh_run_dir(std::path::Path::new("runs"), &config)?,
    };

    let stop = &STOP;
    stop_within_grace_once_asked(out.clone());
    let run_dir = out.clone();
    ctrlc::set_handler(move || {
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!(
                "\ninterrupted twice: exiting now; the run folder keeps its latest complete \
                 checkpoint, if it has one yet"
            );
            let at = critic::run::read_status(&run_dir).map_or(0, |s| s.checkpoint_iteration);
            mark_stopped(
                &run_dir,
                format!(
                    "interrupted twice (a second Ctrl-C), so left at once without saving; the \
                     iterations after the checkpoint (iteration {at}) are trained again on resume"
                ),
            );
            std::process::exit(130);
        }
        eprintln!(
            "\nstopping: finishing this iteration and saving a checkpoint (again to quit now; \
             an iteration that takes more than {} s more is left, keeping the latest checkpoint)",
            STOP_GRACE.as_secs()
        );
    })
    .context("cannot install the signal handler")?;
    // After ctrlc's handlers: SIGTERM is one stop request however often it comes (`timeout`
    // signals the run and then its process group; `systemctl stop` and `pkill` reach a sweep
    // and its runs at once).
    stop_once_on(libc::SIGTERM);
    watch_for_the_sweeps_end();

    let total = config.iterations() * config.batch_size() as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {human_pos}/{human_len} steps  {msg}",
        )
        .expect("valid template"),
    );
    eprintln!(
        "{} {} on {} in {}",
        if cli.resume.is_some() {
            "resuming"
        } else {
            "training"
        },
        config.algo.label(),
        config.env,
        out.display()
    );
    let on_iteration = |trainer: &critic::Trainer, stats: &critic::IterationStats| {
        bar.set_position(stats.env_steps);
        let ret = trainer
            .recent_return()
            .map_or("-".into(), |r| format!("{r:.1}"));
        let eval = stats
            .eval
            .as_ref()
            .map_or(String::new(), |e| format!("  eval {:.1}", e.mean_return));
        let memory = stats.resident_bytes.map_or(String::new(), |b| {
            format!("  {:.0} MiB", critic::memory::mib(b))
        });
        bar.set_message(format!(
            "{:.0} steps/s  return {ret}{eval}{memory}",
            stats.steps_per_second
        ));
    };
    let summary = if cli.resume.is_some() {
        critic::run::resume(&config, &out, stop, on_iteration)
    } else {
        critic::run(&config, &out, stop, on_iteration)
    };
    bar.finish_and_clear();
    let summary = summary?;
    let ret = summary
        .recent_return
        .map_or("no episode finished".into(), |r| format!("{r:.2}"));
    if summary.stopped_early {
        println!(
            "stopped after {} env steps ({} iterations): recent return {ret}; checkpoint saved; continue with `critic --resume {}`",
            summary.env_steps,
            summary.iterations,
            summary.out_dir.display()
        );
        std::process::exit(130);
    }
    print_summary(&summary, &ret);
    Ok(())
}

/// The report of a finished run: results, speed, and where its files are.
fn print_summary(summary: &critic::RunSummary, recent_return: &str) {
    let dir = &summary.out_dir;
    println!(
        "done after {} env steps ({} iterations) in {:.0} s ({:.0} env steps/s); run folder {}",
        summary.env_steps,
        summary.iterations,
        summary.wall_seconds,
        summary.steps_per_second,
        dir.display()
    );
    match &summary.last_eval {
        Some(e) => println!(
            "  final evaluation: return {:.2} +- {:.2}, length {:.1}, value error {:.2}; recent training return {recent_return}",
            e.mean_return, e.std_return, e.mean_length, e.value_error
        ),
        None => {
            println!("  recent training return {recent_return} (no evaluation in this session)")
        }
    }
    println!(
        "  learning curve {}",
        dir.join(critic::run::CURVE_FILE).display()
    );
    if let Some(events) = &summary.event_file {
        println!(
            "  TensorBoard    {} (tensorboard --logdir {})",
            events.display(),
            // `runs/x` -> `runs`; a bare folder name -> `.`, never an empty path.
            dir.parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(std::path::Path::new("."))
                .display()
        );
    }
    if let Some(checkpoint) = &summary.checkpoint {
        println!(
            "  checkpoint     {} (critic --evaluate {})",
            checkpoint.display(),
            dir.display()
        );
    }
}

/// Starts Python when `env` is not a native env. A native env needs no Python, so a
/// `--python-venv` given with one is not checked.
pub(crate) fn start_python_if_needed(env: &str, venv: Option<&std::path::Path>) -> Result<()> {
    if critic::envs::is_native(env) {
        return Ok(());
    }
    let id = critic::envs::task_id(env);
    let known_mujoco = critic::envs::MUJOCO_SHORT_NAMES
        .iter()
        .any(|(_, full)| *full == id);
    match start_python(venv) {
        Ok(()) => Ok(()),
        // A misspelt native name is far more likely than a Gymnasium id on a machine without
        // Python: say which names are known, then why Gymnasium ids cannot be tried.
        Err(e) if !known_mujoco => Err(anyhow::anyhow!(
            "{}; other Gymnasium ids need Python, which is not set up: {e:#}",
            critic::envs::EnvError::UnknownEnv {
                name: env.to_string(),
                known: critic::envs::known_env_ids().join(", "),
            }
        )),
        Err(e) => Err(e),
    }
}

/// `--evaluate RUN_DIR`: loads the run's policy (latest complete checkpoint) and reports
/// deterministic episodes on its env, or on `--env` if given (which must have the same spaces).
fn evaluate_run(dir: &std::path::Path, cli: &Cli) -> Result<()> {
    if let Some(path) = &cli.record {
        critic::envs::video::check_gif_path(path)?;
    }
    let checkpoint = critic::run::checkpoint::resolve(dir)?;
    critic::run::checksums::verify(&checkpoint)?;
    let config = TrainConfig::load_complete(&checkpoint.join(critic::run::checkpoint::CONFIG_FILE))
        .with_context(|| format!("{} does not look like a run folder", dir.display()))?;
    let env_name = cli.env.clone().unwrap_or(config.env.clone());
    start_python_if_needed(&env_name, cli.python_venv.as_deref())?;
    let device = match &cli.device {
        Some(d) => DeviceSpec::parse(d).map_err(anyhow::Error::msg)?,
        None => config.device,
    };
    let policy = critic::TrainedPolicy::load(dir, &device.open()?)?;
    let mut env = critic::envs::make(&env_name)?;
    let seed = cli.seed.unwrap_or(config.seed.wrapping_add(2_000_003));
    let settings = critic::eval::EvalSettings {
        episodes: cli.episodes as usize,
        seed,
        gamma: config.gamma,
        max_steps: config.eval_step_cap(env.max_episode_steps()),
    };
    let stats = policy.evaluate(env.as_mut(), settings)?;
    println!(
        "{} on {}: mean return {:.2} +- {:.2}, mean length {:.1}, value error {:.2} over {} episodes (seeds {seed}..; checkpoint {})",
        config.algo.label(),
        env_name,
        stats.mean_return,
        stats.std_return,
        stats.mean_length,
        stats.value_error,
        cli.episodes,
        policy.checkpoint_dir().display()
    );
    if let Some(path) = &cli.record {
        record(&policy, &env_name, path, seed, settings.max_steps, cli)?;
    }
    Ok(())
}

/// `--record FILE.gif`: one deterministic episode, rendered offscreen, written as a GIF.
fn record(
    policy: &critic::TrainedPolicy,
    env_name: &str,
    path: &std::path::Path,
    seed: u64,
    max_steps: usize,
    cli: &Cli,
) -> Result<()> {
    use rand::SeedableRng;
    let id = critic::envs::task_id(env_name);
    let native = critic::envs::is_classic(&id) || critic::envs::is_registered(env_name);
    if !native {
        // MuJoCo tasks record through Gymnasium's renderer, native or not.
        start_python(cli.python_venv.as_deref())?;
    }
    let skip = cli.frame_skip.unwrap_or(if native { 1 } else { 4 }) as usize;
    let scale = cli.record_scale.unwrap_or(if native { 1 } else { 2 }) as u32;
    // Frames per second of the env's own clock (Gymnasium's render_fps), divided by the skip.
    let env_fps = match id.as_str() {
        "CartPole-v1" => 50,
        "Pendulum-v1" => 30,
        _ if critic::envs::MUJOCO_SHORT_NAMES
            .iter()
            .any(|(_, full)| *full == id) =>
        {
            125
        }
        _ => 30,
    };
    let fps = (env_fps / skip as u32).max(1);
    let mut env = critic::envs::make_for_render(env_name)?;
    policy.check_env(env.as_ref())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let frames =
        critic::envs::video::record_episode_every(env.as_mut(), seed, max_steps, skip, |obs| {
            policy
                .act(obs, critic::ActMode::Deterministic, &mut rng)
                .expect("the env has the policy's spaces (checked above)")
        })?;
    let frames: Vec<_> = frames.iter().map(|f| f.downscale(scale)).collect();
    critic::envs::video::write_gif(path, &frames, fps)?;
    let size = std::fs::metadata(path).map_or(0, |m| m.len());
    println!(
        "recorded {} frames ({}x{}, every {skip} steps, {fps} fps) of the episode with seed {seed} into {} ({} KB)",
        frames.len(),
        frames.first().map_or(0, |f| f.width),
        frames.first().map_or(0, |f| f.height),
        path.display(),
        size / 1024
    );
    Ok(())
}

/// Finds the venv and checks Python and Gymnasium before training starts, so that a missing
/// install is reported at once, with the command that fixes it.
#[cfg(feature = "gymnasium")]
fn start_python(venv: Option<&std::path::Path>) -> Result<()> {
    let info = critic::envs::gymnasium::python_setup(venv)?;
    eprintln!("{info}");
    Ok(())
}

#[cfg(not(feature = "gymnasium"))]
fn start_python(venv: Option<&std::path::Path>) -> Result<()> {
    if venv.is_some() {
        bail!(
            "--python-venv needs the `gymnasium` feature, which is off in this build; rebuild with `--features gymnasium` (it is on by default)"
        );
    }
    Ok(())
}
