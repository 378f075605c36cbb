//! The `critic` command: trains VPG-K or PPO on an env and writes a run folder.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use critic::algo::{Algo, Vpg};
use critic::device::Backend;
use critic::run::fresh_run_dir;
use critic::{TrainConfig, run};
use indicatif::{ProgressBar, ProgressStyle};

/// Train vanilla policy gradient with K value steps (VPG-K) or PPO.
///
/// Without --config, the preset for the algorithm and env is used (configs/ALGO/ENV.toml),
/// else the paper's defaults. Flags override the config.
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
    /// Run folder (must not hold a run). Default: runs/ALGO-ENV-seedSEED.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Backend to compute on.
    #[arg(long, value_parser = Backend::NAMES)]
    device: Option<String>,
    /// The Python venv holding gymnasium[mujoco] (default: $CRITIC_VENV, $VIRTUAL_ENV, or a
    /// `.venv` in this folder or above it).
    #[arg(long, value_name = "PATH")]
    python_venv: Option<PathBuf>,
    /// Evaluate the policy saved in this run folder (deterministic episodes) and exit.
    #[arg(long, value_name = "RUN_DIR")]
    evaluate: Option<PathBuf>,
    /// Episodes for --evaluate.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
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

/// The config the flags ask for: a file or a preset, then the flags on top.
fn resolve(cli: &Cli) -> Result<TrainConfig> {
    let mut config = match &cli.config {
        Some(path) => TrainConfig::load(path)?,
        None => {
            let algo = cli.algo.map_or("vpg", AlgoName::as_str);
            let env = cli.env.as_deref().unwrap_or("Pendulum-v1");
            TrainConfig::preset(algo, env)?
        }
    };
    if let Some(env) = &cli.env {
        config.env = env.clone();
    }
    if let Some(algo) = cli.algo
        && algo.as_str() != config.algo.name()
    {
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
        }
    }
    if let Some(seed) = cli.seed {
        config.seed = seed;
    }
    if let Some(steps) = cli.total_steps {
        config.total_steps = steps;
    }
    if let Some(device) = &cli.device {
        config.device = Backend::parse(device).map_err(anyhow::Error::msg)?;
    }
    config.validate()?;
    Ok(config)
}

fn main() -> Result<()> {
    critic::alloc::keep_large_allocations_in_heap();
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
    let env_id = critic::envs::resolve_id(&config.env);
    if !critic::envs::is_native(env_id) || cli.python_venv.is_some() {
        start_python(cli.python_venv.as_deref())?;
    }
    let out = cli
        .out
        .clone()
        .unwrap_or_else(|| fresh_run_dir(std::path::Path::new("runs"), &config));

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            eprintln!("\ninterrupted twice: exiting without a final checkpoint");
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: finishing this iteration and saving a checkpoint (Ctrl-C again to quit now)");
    })
    .context("cannot install the Ctrl-C handler")?;

    let total = config.iterations() * config.batch_size() as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {human_pos}/{human_len} steps  {msg}",
        )
        .expect("valid template"),
    );
    eprintln!(
        "training {} on {} into {}",
        config.algo.name(),
        config.env,
        out.display()
    );
    let summary = run(&config, &out, &stop, |trainer, stats| {
        bar.set_position(stats.env_steps);
        let ret = trainer
            .recent_return()
            .map_or("-".into(), |r| format!("{r:.1}"));
        let eval = stats
            .eval
            .as_ref()
            .map_or(String::new(), |e| format!("  eval {:.1}", e.mean_return));
        bar.set_message(format!(
            "{:.0} steps/s  return {ret}{eval}",
            stats.steps_per_second
        ));
    });
    bar.finish_and_clear();
    let summary = match summary {
        Ok(summary) => summary,
        Err(e) if out.join("progress.csv").exists() => {
            let saved = format!("training stopped; what was saved is in {}", out.display());
            return Err(anyhow::Error::new(e).context(saved));
        }
        Err(e) => return Err(e.into()),
    };
    let ret = summary
        .recent_return
        .map_or("no episode finished".into(), |r| format!("{r:.2}"));
    println!(
        "{} after {} env steps ({} iterations{}): recent return {ret}; run folder {}",
        if summary.stopped_early {
            "stopped"
        } else {
            "done"
        },
        summary.env_steps,
        summary.iterations,
        if summary.stopped_early {
            ", interrupted"
        } else {
            ""
        },
        summary.out_dir.display()
    );
    Ok(())
}

/// `--evaluate RUN_DIR`: loads the run's policy and reports deterministic episodes on its env.
fn evaluate_run(dir: &std::path::Path, cli: &Cli) -> Result<()> {
    let config = TrainConfig::load(&dir.join("config.toml"))
        .with_context(|| format!("{} does not look like a run folder", dir.display()))?;
    if !critic::envs::is_native(critic::envs::resolve_id(&config.env)) || cli.python_venv.is_some()
    {
        start_python(cli.python_venv.as_deref())?;
    }
    let policy = critic::Policy::load(dir, &config.device.device())?;
    let mut env = critic::envs::wrappers::ClipAction::new(critic::envs::make(&config.env)?);
    let seed = cli.seed.unwrap_or(config.seed.wrapping_add(2_000_003));
    let stats = policy.evaluate(&mut env, cli.episodes as usize, seed, config.gamma)?;
    println!(
        "{} on {}: mean return {:.2}, mean length {:.1}, value error {:.2} over {} episodes (seeds {seed}..)",
        config.algo.name(),
        config.env,
        stats.mean_return,
        stats.mean_length,
        stats.value_error,
        cli.episodes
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
