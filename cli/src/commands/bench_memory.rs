//! `critic bench-memory`: the resident memory of training runs, to show that it stays flat.
//!
//! Trains VPG-50, VPG-100 and PPO (the presets) on one env, each in a process of its own (so
//! that each peak is its own), and samples the process's resident memory after every
//! iteration. Reports the memory after warm-up (`--steady-from`, iteration 100 by default), at
//! the last iteration, the growth between them and the peak. A run whose memory grows by more
//! than `--max-growth-mib` between the two fails the bench (exit 1).

use anyhow::{Context, Result, bail};
use clap::Parser;
use critic::TrainConfig;
use critic::memory::{mib, peak_resident_bytes, resident_bytes};
use critic::train::Trainer;

/// Measure the resident memory of VPG-50, VPG-100 and PPO training runs.
#[derive(Parser, Debug)]
#[command(name = "critic bench-memory")]
pub struct BenchMemoryArgs {
    /// Env to train on.
    #[arg(long, default_value = "Hopper")]
    env: String,
    /// Iterations each run trains.
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(2..))]
    iterations: u64,
    /// The iteration after which memory counts as steady (warm-up before it).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    steady_from: u64,
    /// The most a run's memory may grow between `--steady-from` and the end, in MiB.
    #[arg(long, default_value_t = 16.0)]
    max_growth_mib: f64,
    /// Overlap the critic's update with the next rollout (as training does by default).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    overlap: bool,
    /// The runs to measure: `vpg:K` or `ppo`, comma-separated.
    #[arg(long, default_value = "vpg:50,vpg:100,ppo", value_delimiter = ',')]
    algos: Vec<String>,
    /// Internal: measure this one run in this process and print its samples.
    #[arg(long, hide = true)]
    only: Option<String>,
}

/// What one run's process reports: resident MiB after the steady iteration and at the end,
/// and the peak.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    steady: f64,
    end: f64,
    peak: f64,
}

/// The config of `algo` (`vpg:K` or `ppo`) on `env`, trained for `iterations` iterations.
fn config_of(algo: &str, args: &BenchMemoryArgs) -> Result<TrainConfig> {
    let (name, k) = match algo.split_once(':') {
        Some(("vpg", k)) => (
            "vpg",
            Some(k.parse::<usize>().with_context(|| {
                format!("--algos: `{algo}`: K must be a whole number, as in vpg:50")
            })?),
        ),
        None if algo == "ppo" || algo == "vpg" => (algo, None),
        _ => bail!("--algos: `{algo}` is neither `vpg:K` nor `ppo`"),
    };
    let mut config = TrainConfig::preset(name, &args.env)?;
    if let (critic::Algo::Vpg(v), Some(k)) = (&mut config.algo, k) {
        v.value_steps = k;
    }
    config.eval_every = 0;
    config.overlap = args.overlap;
    config.total_steps = args.iterations * config.batch_size() as u64;
    config.validate()?;
    Ok(config)
}

/// Trains one run here and returns its samples.
fn measure(algo: &str, args: &BenchMemoryArgs) -> Result<Sample> {
    let config = config_of(algo, args)?;
    let envs = critic::envs::make_vec(&config.env, config.num_envs)?;
    let mut trainer = Trainer::builder(config).envs(envs).build()?;
    let mut steady = None;
    for i in 1..=args.iterations {
        trainer.iteration()?;
        if i == args.steady_from.min(args.iterations - 1) {
            steady = resident_bytes();
        }
    }
    let unknown = || anyhow::anyhow!("this platform does not tell a process's resident memory");
    Ok(Sample {
        steady: mib(steady.ok_or_else(unknown)?),
        end: mib(resident_bytes().ok_or_else(unknown)?),
        peak: mib(peak_resident_bytes().ok_or_else(unknown)?),
    })
}

/// `critic bench-memory ...`: parses `args` (the words after `bench-memory`) and prints the
/// table.
pub fn main(args: impl IntoIterator<Item = std::ffi::OsString>) -> Result<()> {
    let args = BenchMemoryArgs::parse_from(
        std::iter::once(std::ffi::OsString::from("critic bench-memory")).chain(args),
    );
    crate::start_python_if_needed(&args.env, None)?;
    if let Some(algo) = &args.only {
        let s = measure(algo, &args)?;
        println!("{} {} {}", s.steady, s.end, s.peak);
        return Ok(());
    }
    for algo in &args.algos {
        config_of(algo, &args)?;
    }
    let exe = std::env::current_exe().context("cannot find this program's own path")?;
    let steady_at = args.steady_from.min(args.iterations - 1);
    eprintln!(
        "critic bench-memory: {} iterations of each of {} on {}, overlap {}, one process each",
        args.iterations,
        args.algos.join(", "),
        args.env,
        args.overlap
    );
    println!(
        "\n| run on {} | MiB at iteration {steady_at} | MiB at iteration {} | growth MiB | peak MiB |",
        args.env, args.iterations
    );
    println!("|---|---:|---:|---:|---:|");
    let mut grew = Vec::new();
    for algo in &args.algos {
        let out = std::process::Command::new(&exe)
            .args(["bench-memory", "--only", algo, "--env", &args.env])
            .args(["--iterations", &args.iterations.to_string()])
            .args(["--steady-from", &args.steady_from.to_string()])
            .args(["--overlap", &args.overlap.to_string()])
            .stderr(std::process::Stdio::inherit())
            .output()
            .with_context(|| format!("cannot run {}", exe.display()))?;
        if !out.status.success() {
            bail!("the {algo} run failed ({})", out.status);
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let v: Vec<f64> = text
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("the {algo} run printed {text:?}"))?;
        let [steady, end, peak] = v[..] else {
            bail!("the {algo} run printed {text:?}");
        };
        let growth = end - steady;
        println!("| {algo} | {steady:.1} | {end:.1} | {growth:+.1} | {peak:.1} |");
        if growth > args.max_growth_mib {
            grew.push(format!("{algo} grew by {growth:.1} MiB"));
        }
    }
    if !grew.is_empty() {
        bail!(
            "memory grew after warm-up by more than --max-growth-mib {}: {}",
            args.max_growth_mib,
            grew.join(", ")
        );
    }
    Ok(())
}
