//! `critic sweep`: a grid of runs, up to `--jobs` at once, each a `critic` process of its own,
//! into one sweep folder; then the figures and summary of `critic plot`.
//!
//! The sweep folder holds `sweep.json` (the grid and its runs), `configs/NAME.toml`,
//! `runs/NAME/` (ordinary run folders) and `logs/NAME.log` (each process's output). A rerun of
//! the same command skips finished runs and resumes the others from their checkpoints.
//! Ctrl-C (or SIGTERM) asks every run to checkpoint and stop; the sweep then exits with 130.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use critic::run::checkpoint::CONFIG_FILE;
use critic::run::{RunState, read_status};
use critic::sweep::{CONFIGS_DIR, Grid, LOGS_DIR, MANIFEST_FILE, Manifest, SetAxis, parse_seeds};
use indicatif::{ProgressBar, ProgressStyle};

/// Set by SIGTERM: one request to stop the sweep, however often it comes.
static TERMINATED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigterm(_: libc::c_int) {
    TERMINATED.store(true, Ordering::SeqCst);
}

/// Train a grid of runs (envs x algorithms x --set values x seeds), several at once, then draw
/// the figures and summary.md of `critic plot` into SWEEP/plots.
#[derive(Parser, Debug)]
#[command(name = "critic sweep")]
pub struct SweepArgs {
    /// Envs, comma-separated (as --env takes them).
    #[arg(long, required = true, value_delimiter = ',')]
    envs: Vec<String>,
    /// Algorithm settings, comma-separated: vpg:K (K value steps), vpg, ppo.
    #[arg(long, required = true, value_delimiter = ',')]
    algos: Vec<String>,
    /// Seeds: 1-5, 1,2,7 or 1-3,10.
    #[arg(long, default_value = "1")]
    seeds: String,
    /// Env steps per run (default: each preset's budget).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    total_steps: Option<u64>,
    /// A config key and its values, KEY=V1,V2 (repeatable; each adds an axis): gae_lambda=0.95,1.0,
    /// epochs=1,10 (an algorithm's keys need no `algo.`), normalize_rewards=true,false.
    #[arg(long = "set", value_name = "KEY=V1,V2")]
    sets: Vec<String>,
    /// Runs at once (default: one per core). Each run computes on one thread (its envs step
    /// in its training thread, without overlap), so N jobs keep N cores busy.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    jobs: Option<u64>,
    /// The sweep folder (default: sweeps/sweep-HASH, the same for the same grid).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The Python venv, for envs that need Gymnasium (passed to each run).
    #[arg(long, value_name = "PATH")]
    python_venv: Option<PathBuf>,
    /// Do not draw the figures at the end.
    #[arg(long)]
    no_plot: bool,
    /// List the runs the grid expands to, with where each stands, and exit.
    #[arg(long)]
    dry_run: bool,
    /// Where the runs run: `local` processes, or `slurm`: one Slurm job array, a task per run
    /// (see the --partition, --time, --cpus-per-task, --max-running, --signal-lead and
    /// --sbatch-arg options).
    #[arg(long, default_value = "local", value_parser = ["local", "slurm"])]
    launcher: String,
    #[command(flatten)]
    slurm: super::slurm::SlurmArgs,
}

/// What a run of the sweep needs at the start.
enum Todo {
    /// Finished: nothing to do.
    Done,
    /// A run folder with a config: `critic --resume`.
    Resume,
    /// No run folder yet (or an empty one): `critic --config`.
    Start,
}

fn todo(run_dir: &Path) -> Todo {
    match read_status(run_dir) {
        Some(s) if s.state == RunState::Finished => Todo::Done,
        _ if run_dir.join(CONFIG_FILE).is_file() => Todo::Resume,
        _ => Todo::Start,
    }
}

/// Whether a run that exited with `status` was stopped by a signal with its checkpoint saved
/// (exit 130, `status.json` saying `stopped`), rather than failed.
fn stopped_by_a_signal(status: std::process::ExitStatus, run_dir: &Path) -> bool {
    status.code() == Some(130) && read_status(run_dir).is_some_and(|s| s.state == RunState::Stopped)
}

/// A run process in flight.
struct Running {
    index: usize,
    child: Child,
    started: Instant,
    /// Env steps its `progress.csv` showed when it started, and shows now.
    steps_at_start: u64,
    steps_now: u64,
}

/// Env steps of the last row of a run's `progress.csv` (0 without one).
fn logged_steps(run_dir: &Path) -> u64 {
    critic::run::progress::read_column(&run_dir.join(critic::run::PROGRESS_FILE), "env_steps")
        .ok()
        .and_then(|rows| rows.last().map(|p| p.0 as u64))
        .unwrap_or(0)
}

/// The last evaluation return in a run's `progress.csv`.
fn last_eval(run_dir: &Path) -> Option<f64> {
    critic::run::progress::read_column(&run_dir.join(critic::run::PROGRESS_FILE), "eval_return")
        .ok()?
        .last()
        .map(|p| p.1)
}

/// Prints a line above the progress bar (also when the bar is hidden, without a terminal).
fn say(bar: &ProgressBar, line: impl AsRef<str>) {
    bar.suspend(|| eprintln!("{}", line.as_ref()));
}

/// The last `n` lines of a log file.
pub(crate) fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join("\n    ")
}

/// Takes the lock of the sweep folder `dir` (its `.lock`, as a run folder's) for as long as
/// the returned value lives, or refuses at once, naming the process that holds it: two sweeps
/// on one folder would each take the other's runs for failures.
fn lock(dir: &Path) -> Result<critic::run::FolderLock> {
    Ok(critic::run::FolderLock::take(
        dir,
        Duration::ZERO,
        |holder| {
            let pid = holder.split_whitespace().next().unwrap_or("?");
            format!(
                "{} is in use by another critic sweep (pid {holder}); wait for it to finish, or \
             stop it (Ctrl-C in its terminal, or kill -INT {pid}) and rerun this command",
                dir.display()
            )
        },
    )?)
}

/// The manifest of the sweep folder `dir`.
fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read {}: is {} a sweep folder?",
            path.display(),
            dir.display()
        )
    })?;
    serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a sweep manifest; give another --out",
            path.display()
        )
    })
}

/// Whether the folder `dir` has this grid's manifest; `false` without a manifest, an error
/// naming the grid it holds when it has another's.
fn holds_this_grid(dir: &Path, grid: &Grid) -> Result<bool> {
    if !dir.join(MANIFEST_FILE).is_file() {
        return Ok(false);
    }
    let old = read_manifest(dir)?;
    if old.grid != *grid {
        let g = &old.grid;
        let sets: Vec<String> = g
            .sets
            .iter()
            .map(|a| format!("--set {}={}", a.key, a.values.join(",")))
            .collect();
        bail!(
            "{} holds another sweep (its grid: --envs {} --algos {} --seeds {} --total-steps {}{}); repeat that sweep's command to continue it, or give another --out for this one",
            dir.display(),
            g.envs.join(","),
            g.algos.join(","),
            g.seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(","),
            g.total_steps
                .map_or("(each preset's)".to_string(), |t| t.to_string()),
            sets.iter().map(|s| format!(" {s}")).collect::<String>()
        );
    }
    Ok(true)
}

/// Creates the sweep folder with its manifest and configs, or checks that the folder's
/// manifest is this grid's.
fn prepare(dir: &Path, grid: &Grid, manifest: &Manifest, configs: &[String]) -> Result<()> {
    if holds_this_grid(dir, grid)? {
        return Ok(());
    }
    // Empty but for the lock this sweep holds.
    if dir.is_dir()
        && std::fs::read_dir(dir)?.any(|e| e.is_ok_and(|e| e.file_name() != critic::run::LOCK_FILE))
    {
        bail!(
            "{} exists and is not a sweep folder (it has no {MANIFEST_FILE}); give another --out",
            dir.display()
        );
    }
    for sub in [CONFIGS_DIR, LOGS_DIR, critic::sweep::RUNS_DIR] {
        std::fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("cannot create {}", dir.join(sub).display()))?;
    }
    for (run, config) in manifest.runs.iter().zip(configs) {
        critic::run::checkpoint::write_durably(&dir.join(&run.config), config.as_bytes())?;
    }
    // The manifest last: a folder with a manifest has all its configs.
    let json = serde_json::to_string_pretty(manifest).expect("manifest serialises");
    critic::run::checkpoint::write_durably(&dir.join(MANIFEST_FILE), json.as_bytes())?;
    Ok(())
}

/// The `critic` command that trains `run` of the sweep in `dir` (starts it, or with `resume`
/// resumes it) with its envs on `threads` threads (1: in the training thread, without overlap:
/// these change only the speed), its output appended to the run's log.
fn run_command(
    dir: &Path,
    run: &critic::sweep::ManifestRun,
    resume: bool,
    venv: Option<&Path>,
    threads: u32,
) -> Result<Command> {
    let exe = std::env::current_exe().context("cannot find the critic binary")?;
    let log_path = dir.join(LOGS_DIR).join(format!("{}.log", run.name));
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("cannot open {}", log_path.display()))?;
    let run_dir = dir.join(&run.dir);
    let mut cmd = Command::new(exe);
    if resume {
        cmd.arg("--resume").arg(&run_dir);
    } else {
        cmd.arg("--config")
            .arg(dir.join(&run.config))
            .arg("--out")
            .arg(&run_dir);
    }
    // With one thread the envs step in the training thread, with no overlap thread.
    let overlap = if threads > 1 { "true" } else { "false" };
    cmd.args(["--env-threads", &threads.to_string(), "--overlap", overlap])
        .env("RAYON_NUM_THREADS", "1")
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    if let Some(venv) = venv {
        cmd.arg("--python-venv").arg(venv);
    }
    Ok(cmd)
}

/// Starts `run` as a `critic` process on one compute thread, in its own process group (so a
/// Ctrl-C in the terminal reaches only the sweep, which passes it on once), that checkpoints and
/// stops if the sweep dies.
fn spawn(
    dir: &Path,
    run: &critic::sweep::ManifestRun,
    resume: bool,
    venv: Option<&Path>,
) -> Result<Child> {
    use std::os::unix::process::CommandExt;
    let mut cmd = run_command(dir, run, resume, venv, 1)?;
    cmd.process_group(0);
    // The run stops with a checkpoint when this sweep dies, even by kill -9: the kernel sends
    // it SWEEP_GONE_SIGNAL, which it takes as one request to stop however often it comes (not
    // SIGTERM, which as a second signal would mean "quit now"). It ignores the signal until its
    // handler is in place, then compares its parent with the pid given here.
    cmd.env(crate::SWEEP_PID_VAR, std::process::id().to_string());
    // SAFETY: signal and prctl are async-signal-safe and touch nothing of the parent's.
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(crate::SWEEP_GONE_SIGNAL, libc::SIG_IGN);
            libc::prctl(libc::PR_SET_PDEATHSIG, crate::SWEEP_GONE_SIGNAL);
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("cannot start the run {}", run.name))
}

/// `critic sweep-task DIR INDEX`: what one Slurm array task runs. Trains run INDEX of the sweep
/// in DIR: starts it, resumes it from its latest checkpoint, or exits 0 at once when it has
/// finished. Replaces this process with the run's `critic` (so signals reach it directly),
/// whose output is appended to the run's log; it takes SIGUSR1 from the batch script as one
/// request to checkpoint and stop.
#[derive(Parser, Debug)]
#[command(name = "critic sweep-task")]
pub struct TaskArgs {
    /// The sweep folder.
    dir: PathBuf,
    /// The run's index in the sweep's manifest (the array task id).
    index: usize,
    /// Threads the run's envs step on.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: u32,
    /// The Python venv, for envs that need Gymnasium.
    #[arg(long, value_name = "PATH")]
    python_venv: Option<PathBuf>,
}

/// `critic sweep-task ...` (see [`TaskArgs`]).
pub fn task_main(args: impl IntoIterator<Item = std::ffi::OsString>) -> Result<()> {
    use std::os::unix::process::CommandExt;
    let args = TaskArgs::parse_from(
        std::iter::once(std::ffi::OsString::from("critic sweep-task")).chain(args),
    );
    let manifest = read_manifest(&args.dir)?;
    let Some(run) = manifest.runs.get(args.index) else {
        bail!(
            "the sweep in {} has {} runs (0 to {}); there is no run {}",
            args.dir.display(),
            manifest.runs.len(),
            manifest.runs.len().saturating_sub(1),
            args.index
        );
    };
    let resume = match todo(&args.dir.join(&run.dir)) {
        Todo::Done => {
            println!("{}: finished; nothing to do", run.name);
            return Ok(());
        }
        Todo::Resume => true,
        Todo::Start => false,
    };
    let mut cmd = run_command(
        &args.dir,
        run,
        resume,
        args.python_venv.as_deref(),
        args.threads,
    )?;
    // The batch script is this process's parent, and stays the run's (see crate::SWEEP_PID_VAR).
    // SAFETY: getppid has no preconditions.
    cmd.env(crate::SWEEP_PID_VAR, unsafe { libc::getppid() }.to_string());
    let error = cmd.exec();
    Err(error).with_context(|| format!("cannot start the run {}", run.name))
}

pub fn main(args: impl IntoIterator<Item = std::ffi::OsString>) -> Result<()> {
    let args = SweepArgs::parse_from(
        std::iter::once(std::ffi::OsString::from("critic sweep")).chain(args),
    );
    let grid = Grid {
        envs: args.envs.iter().map(|e| e.trim().to_string()).collect(),
        algos: args.algos.iter().map(|a| a.trim().to_string()).collect(),
        seeds: parse_seeds(&args.seeds)?,
        total_steps: args.total_steps,
        sets: args
            .sets
            .iter()
            .map(|s| SetAxis::parse(s))
            .collect::<Result<_, _>>()?,
    };
    let planned = grid.runs()?;
    if args.launcher == "slurm" {
        super::slurm::check_signal_lead(&args.slurm)?;
    }
    // Every env must exist before any run starts (a misspelt one would fail each of its runs).
    for env in &grid.envs {
        crate::start_python_if_needed(env, args.python_venv.as_deref())?;
        critic::envs::make(env).with_context(|| format!("--envs: cannot make `{env}`"))?;
    }
    let manifest = grid.manifest(&planned);
    let configs: Vec<String> = planned.iter().map(|r| r.config.to_toml()).collect();
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("sweeps").join(grid.default_folder_name()));
    if args.dry_run {
        // Refused as the sweep itself would refuse it.
        if holds_this_grid(&dir, &grid)? && args.launcher == "slurm" {
            return super::slurm::report(&dir, &read_manifest(&dir)?, &args.slurm).map(|_| ());
        }
        for (run, plan) in manifest.runs.iter().zip(&planned) {
            let run_dir = dir.join(&run.dir);
            let state: String = match todo(&run_dir) {
                Todo::Done => "finished".into(),
                _ if critic::run::is_locked(&run_dir) => {
                    "running (another process trains it)".into()
                }
                _ if critic::run::was_killed(&run_dir) => format!(
                    "ended without a word (status.json says running but no process holds its \
                     lock: {}), to resume",
                    critic::run::KILLED_CAUSES
                ),
                Todo::Resume => "to resume".into(),
                Todo::Start => "to start".into(),
            };
            println!(
                "{}  {} env steps  {state}",
                run.name,
                plan.config.iterations() * plan.config.batch_size() as u64
            );
        }
        println!("{} runs into {}", manifest.runs.len(), dir.display());
        return Ok(());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let _lock = lock(&dir)?;
    prepare(&dir, &grid, &manifest, &configs)?;
    if args.launcher == "slurm" {
        // The manifest on disk, with the jobs submitted before.
        let manifest = read_manifest(&dir)?;
        return super::slurm::submit(&dir, &manifest, &args.slurm, args.python_venv.as_deref());
    }

    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = args
        .jobs
        .map_or(cores, |j| j as usize)
        .min(manifest.runs.len().max(1));
    let mut pending: VecDeque<(usize, bool)> = VecDeque::new();
    let (mut skipped, mut todo_steps, mut done_steps) = (0usize, 0u64, 0u64);
    for (i, (run, plan)) in manifest.runs.iter().zip(&planned).enumerate() {
        let run_dir = dir.join(&run.dir);
        let total = plan.config.iterations() * plan.config.batch_size() as u64;
        match todo(&run_dir) {
            Todo::Done => skipped += 1,
            t => {
                todo_steps += total;
                done_steps += logged_steps(&run_dir).min(total);
                pending.push_back((i, matches!(t, Todo::Resume)));
            }
        }
    }
    let n = manifest.runs.len();
    eprintln!(
        "sweep {}: {n} runs ({skipped} finished, {} to run), {jobs} at once with one thread each; rerun the same command to continue it",
        dir.display(),
        pending.len(),
    );

    let presses = Arc::new(AtomicUsize::new(0));
    let flag = presses.clone();
    ctrlc::set_handler(move || {
        flag.fetch_add(1, Ordering::SeqCst);
    })
    .context("cannot install the signal handler")?;
    // After ctrlc's: SIGTERM is one stop request however often it comes.
    super::train::set_signal_handler(libc::SIGTERM, on_sigterm);

    let bar = ProgressBar::new(todo_steps.max(1));
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {human_pos}/{human_len} env steps  ETA {eta}  {msg}",
        )
        .expect("valid template"),
    );
    bar.set_position(done_steps);
    bar.reset_eta();
    let mut running: Vec<Running> = Vec::new();
    let (mut finished, mut failed, mut stopped_runs) = (skipped, Vec::<String>::new(), 0usize);
    let mut signalled = 0usize;
    let mut last_poll = Instant::now() - Duration::from_secs(10);
    let message =
        |finished: usize, running: usize| format!("runs {finished}/{n} done, {running} running");
    loop {
        // Stop requests so far: each Ctrl-C (or SIGHUP), and SIGTERM once.
        let presses_now =
            presses.load(Ordering::SeqCst) + usize::from(TERMINATED.load(Ordering::SeqCst));
        if presses_now > signalled {
            if signalled == 0 {
                say(
                    &bar,
                    "stopping: every run finishes its iteration and saves a checkpoint (Ctrl-C again to stop them at once)",
                );
            }
            // The first request reaches each run as the sweep's own stop request, which the run
            // counts once however often it comes (it may also have had a SIGTERM of its own);
            // a later one as SIGINT, which quits a run that is stopping already at once.
            let signal = if signalled == 0 {
                crate::SWEEP_GONE_SIGNAL
            } else {
                libc::SIGINT
            };
            for r in &running {
                // SAFETY: kill(2) on the pid of a child this process has not reaped yet.
                unsafe {
                    libc::kill(r.child.id() as i32, signal);
                }
            }
            signalled = presses_now;
        }
        while signalled == 0 && running.len() < jobs {
            let Some((index, resume)) = pending.pop_front() else {
                break;
            };
            let run = &manifest.runs[index];
            if critic::run::was_killed(&dir.join(&run.dir)) {
                say(
                    &bar,
                    format!(
                        "{}: ended without a word (status.json said running, no process held its \
                         lock: {}); resuming it from its latest checkpoint",
                        run.name,
                        critic::run::KILLED_CAUSES
                    ),
                );
            }
            let child = spawn(&dir, run, resume, args.python_venv.as_deref())?;
            let steps = logged_steps(&dir.join(&run.dir));
            running.push(Running {
                index,
                child,
                started: Instant::now(),
                steps_at_start: steps,
                steps_now: steps,
            });
        }
        if running.is_empty() {
            break;
        }
        let mut i = 0;
        while i < running.len() {
            let status = running[i].child.try_wait()?;
            let Some(status) = status else {
                i += 1;
                continue;
            };
            let r = running.swap_remove(i);
            let run = &manifest.runs[r.index];
            let run_dir = dir.join(&run.dir);
            let secs = r.started.elapsed().as_secs_f64();
            let steps = logged_steps(&run_dir);
            bar.inc(steps.saturating_sub(r.steps_now));
            let log = dir.join(LOGS_DIR).join(format!("{}.log", run.name));
            if status.success() {
                finished += 1;
                let eval = last_eval(&run_dir)
                    .map_or(String::new(), |e| format!(", final evaluation {e:.1}"));
                say(
                    &bar,
                    format!(
                        "[{finished}/{n}] {}: finished {} steps in {secs:.0} s{eval}",
                        run.name,
                        steps - r.steps_at_start.min(steps)
                    ),
                );
            } else if signalled > 0 || stopped_by_a_signal(status, &run_dir) {
                // Stopped by this sweep, or by a signal of its own (a SIGTERM sent to the run):
                // either way with its checkpoint, to resume, not a failure.
                stopped_runs += 1;
                let at = match critic::run::checkpoint::latest(&run_dir).ok().flatten() {
                    Some(_) => match read_status(&run_dir) {
                        Some(s) => {
                            format!("with a checkpoint at {} env steps", s.checkpoint_env_steps)
                        }
                        None => "with a checkpoint".to_string(),
                    },
                    None => "before its first checkpoint".to_string(),
                };
                let whose = if signalled > 0 {
                    ""
                } else {
                    " (by a signal sent to it)"
                };
                say(&bar, format!("stopped {}{whose} {at}", run.name));
            } else {
                failed.push(run.name.clone());
                say(
                    &bar,
                    format!(
                        "FAILED {} ({status}) after {secs:.0} s; {}:\n    {}",
                        run.name,
                        log.display(),
                        tail(&log, 4)
                    ),
                );
            }
        }
        if last_poll.elapsed() >= Duration::from_secs(1) {
            for r in &mut running {
                let now = logged_steps(&dir.join(&manifest.runs[r.index].dir));
                bar.inc(now.saturating_sub(r.steps_now));
                r.steps_now = r.steps_now.max(now);
            }
            last_poll = Instant::now();
        }
        bar.set_message(message(finished, running.len()));
        std::thread::sleep(Duration::from_millis(100));
    }
    bar.finish_and_clear();
    if signalled > 0 {
        eprintln!(
            "sweep stopped: {finished} of {n} runs finished, {stopped_runs} stopped with a checkpoint, {} not started; rerun the same command to continue",
            pending.len()
        );
        std::process::exit(130);
    }
    println!(
        "sweep {}: {finished} of {n} runs finished{}",
        dir.display(),
        if failed.is_empty() {
            String::new()
        } else {
            format!(", {} failed: {}", failed.len(), failed.join(", "))
        }
    );
    if !args.no_plot && finished > 0 {
        super::plot::draw(&[dir.clone()], &dir.join("plots"), &[1_000_000, 5_000_000])?;
    }
    if !failed.is_empty() {
        bail!(
            "{} runs failed (their logs are in {}); fix the cause and rerun the same command to resume them",
            failed.len(),
            dir.join(LOGS_DIR).display()
        );
    }
    if stopped_runs > 0 {
        eprintln!(
            "{stopped_runs} runs were stopped by a signal sent to them, with their checkpoints; \
             rerun the same command to continue them"
        );
        std::process::exit(130);
    }
    Ok(())
}
