//! `critic sweep --launcher slurm`: a sweep's runs as one Slurm job array, a task per run.
//!
//! The sweep folder must be on a filesystem every node sees, and the `critic` binary (and the
//! Python venv, for Gymnasium envs) at the same path on every node. `critic sweep ... --launcher
//! slurm` writes `slurm/sweep-N.sbatch` (readable, editable, submittable by hand) and submits it
//! with `sbatch`: one array task per run that is neither finished nor queued, each running
//! `critic sweep-task DIR INDEX`, which starts that run or resumes it from its latest checkpoint
//! and exits 0 at once for a finished one. The job ids go into `sweep.json`.
//!
//! Time limits and preemption lose nothing: the script asks for SIGTERM `--signal-lead`
//! seconds before the limit (`--signal=B:TERM@LEAD`; Slurm may send it up to 30 s earlier, even
//! while the task starts) and passes it on to the run as one stop request, repeated until the
//! run has taken it; the run checkpoints and exits 130, and the script requeues its task, which
//! resumes the run bit for bit. `scancel --signal=TERM` and `scontrol requeue` of a running task go the
//! same way. Rerunning the same `critic sweep` command reports where each run stands (from the
//! run folders' `status.json` and `squeue`) and submits only the runs that are neither finished
//! nor queued.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use critic::run::{RunState, read_status};
use critic::sweep::{MANIFEST_FILE, Manifest, SlurmJob};

/// The options of the Slurm launcher.
#[derive(clap::Args, Debug, Clone)]
pub struct SlurmArgs {
    /// Slurm: the partition (`#SBATCH --partition`; default: the cluster's default).
    #[arg(long, value_name = "NAME")]
    partition: Option<String>,
    /// Slurm: the time limit of each task, as sbatch takes it (`--time`, e.g. 4:00:00).
    #[arg(long, value_name = "TIME")]
    time: Option<String>,
    /// Slurm: CPUs per task, the run's threads (its envs step on them, `--env-threads`).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    cpus_per_task: u32,
    /// Slurm: the most tasks running at once (the array's `%N`).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    max_running: Option<u32>,
    /// Slurm: seconds before the time limit at which a task is told to checkpoint and requeue.
    #[arg(long, default_value_t = 180, value_parser = clap::value_parser!(u32).range(1..=65535))]
    signal_lead: u32,
    /// Slurm: an argument passed to sbatch as it is (repeatable), e.g. --sbatch-arg=--mem=4G.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
    /// Slurm: seconds to wait for squeue, sbatch or scancel before giving up (submitting
    /// nothing).
    #[arg(long, value_name = "S", default_value_t = 120, value_parser = clap::value_parser!(u64).range(1..))]
    slurm_timeout: u64,
}

impl SlurmArgs {
    fn timeout(&self) -> Duration {
        Duration::from_secs(self.slurm_timeout)
    }
}

/// Runs one of Slurm's commands, giving up after `timeout` (a controller that does not answer
/// makes them retry for a long time): its output, or an error that says what failed.
fn run_slurm(program: &str, args: &[&str], timeout: Duration) -> Result<Output> {
    let mut child = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| {
            format!("cannot run {program} (is Slurm's client on PATH, and SLURM_CONF set?)")
        })?;
    // Read both pipes while waiting, so that a long output cannot block the command.
    fn drain(pipe: Option<impl Read + Send + 'static>) -> std::thread::JoinHandle<Vec<u8>> {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut pipe) = pipe {
                let _ = pipe.read_to_end(&mut bytes);
            }
            bytes
        })
    }
    let stdout = drain(child.stdout.take());
    let stderr = drain(child.stderr.take());
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child
            .try_wait()
            .context("cannot wait for a Slurm command")?
        {
            break status;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            bail!(
                "`{program} {}` did not answer within {} s (is the Slurm controller up?); \
                 nothing was submitted. Rerun once it answers, or give a longer --slurm-timeout",
                args.join(" "),
                timeout.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Ok(Output {
        status,
        stdout: stdout.join().unwrap_or_default(),
        stderr: stderr.join().unwrap_or_default(),
    })
}

/// How early Slurm may send the `--signal` warning: it checks time limits about every 30 s and
/// sends the signal at the first check that is within this margin of the signal's time.
const SLURM_SIGNAL_EARLY_S: u64 = 30;

/// The seconds of a Slurm time limit as sbatch takes it (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH`,
/// `D-HH:MM`, `D-HH:MM:SS`); `None` for `UNLIMITED` or `INFINITE`.
fn time_limit_seconds(time: &str) -> Result<Option<u64>> {
    let bad = || {
        anyhow::anyhow!(
            "--time {time:?} is not a Slurm time limit: give minutes (60), MM:SS, HH:MM:SS, \
             D-HH, D-HH:MM or D-HH:MM:SS"
        )
    };
    let t = time.trim();
    if t.eq_ignore_ascii_case("unlimited") || t.eq_ignore_ascii_case("infinite") {
        return Ok(None);
    }
    let number = |s: &str| -> Result<u64> {
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        }
        s.parse().map_err(|_| bad())
    };
    let (days, rest) = match t.split_once('-') {
        Some((d, rest)) => (Some(number(d)?), rest),
        None => (None, t),
    };
    let parts = rest.split(':').map(number).collect::<Result<Vec<u64>>>()?;
    let seconds = match (days, parts.as_slice()) {
        (None, [m]) => m * 60,
        (None, [m, s]) => m * 60 + s,
        (None, [h, m, s]) => h * 3600 + m * 60 + s,
        (Some(d), [h]) => d * 86400 + h * 3600,
        (Some(d), [h, m]) => d * 86400 + h * 3600 + m * 60,
        (Some(d), [h, m, s]) => d * 86400 + h * 3600 + m * 60 + s,
        _ => return Err(bad()),
    };
    Ok(Some(seconds))
}

/// Refuses a `--signal-lead` that is not shorter than `--time`, and warns when Slurm's early
/// signal may come as each task starts (then each attempt trains little before it requeues).
pub fn check_signal_lead(args: &SlurmArgs) -> Result<()> {
    let Some(time) = &args.time else {
        return Ok(());
    };
    let Some(limit) = time_limit_seconds(time)? else {
        return Ok(());
    };
    let lead = u64::from(args.signal_lead);
    if lead >= limit {
        bail!(
            "--signal-lead {lead} is not shorter than --time {time} ({limit} s): every task would \
             be told to stop as it starts; give a --signal-lead under {limit} s (it only needs \
             the time of one iteration and a checkpoint), or a longer --time"
        );
    }
    if lead + SLURM_SIGNAL_EARLY_S >= limit {
        eprintln!(
            "warning: Slurm may send the stop signal up to {SLURM_SIGNAL_EARLY_S} s before \
             --signal-lead {lead}, so with --time {time} ({limit} s) it may come as a task starts; \
             each task then trains for as little as {} s before it requeues",
            limit.saturating_sub(lead + SLURM_SIGNAL_EARLY_S)
        );
    }
    Ok(())
}

/// Where a run of a submitted sweep stands.
#[derive(Clone, Debug, PartialEq)]
enum Standing {
    Finished,
    Running,
    Pending,
    /// Its run stopped with an error; the end of its log.
    Failed(String),
    /// Stopped (a signal, a time limit) or killed, and not queued: to resubmit.
    Stopped,
    /// Never started and not queued.
    Missing,
}

impl Standing {
    fn label(&self) -> String {
        match self {
            Standing::Finished => "finished".into(),
            Standing::Running => "running".into(),
            Standing::Pending => "pending".into(),
            Standing::Failed(log) => format!("failed:\n    {log}"),
            Standing::Stopped => "stopped, not queued".into(),
            Standing::Missing => "missing (not started, not queued)".into(),
        }
    }

    fn queued(&self) -> bool {
        matches!(self, Standing::Running | Standing::Pending)
    }
}

/// The array tasks of `jobs` that Slurm still holds, by run index: `true` when running.
fn queued_tasks(jobs: &[SlurmJob], timeout: Duration) -> Result<BTreeMap<usize, bool>> {
    let mut out = BTreeMap::new();
    if jobs.is_empty() {
        return Ok(out);
    }
    let ids: Vec<&str> = jobs.iter().map(|j| j.job_id.as_str()).collect();
    let ids = ids.join(",");
    let output = run_slurm("squeue", &["-h", "-r", "-o", "%i %T", "-j", &ids], timeout)?;
    if !output.status.success() {
        let error = String::from_utf8_lossy(&output.stderr);
        // squeue fails so for job ids it no longer knows (long finished): none is queued.
        if !error.contains("Invalid job id") {
            bail!(
                "squeue failed ({}): {}; nothing was submitted, since without Slurm's queue \
                 the runs still queued or running cannot be told from those to submit again. \
                 Rerun once squeue works",
                output.status,
                error.trim()
            );
        }
        return Ok(out);
    }
    let text = String::from_utf8_lossy(&output.stdout);
    for line in text.lines() {
        let mut fields = line.split_whitespace();
        let (Some(id), Some(state)) = (fields.next(), fields.next()) else {
            continue;
        };
        let Some((job, task)) = id.split_once('_') else {
            continue;
        };
        let Ok(task) = task.parse::<usize>() else {
            continue;
        };
        if !jobs.iter().any(|j| j.job_id == job) {
            continue;
        }
        let active = matches!(
            state,
            "RUNNING" | "COMPLETING" | "CONFIGURING" | "SUSPENDED"
        );
        let waiting = matches!(
            state,
            "PENDING" | "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED"
        );
        if active || waiting {
            out.insert(task, active);
        }
    }
    Ok(out)
}

fn standing(dir: &Path, manifest: &Manifest, queued: &BTreeMap<usize, bool>, i: usize) -> Standing {
    let run = &manifest.runs[i];
    let run_dir = dir.join(&run.dir);
    let status = read_status(&run_dir);
    if status
        .as_ref()
        .is_some_and(|s| s.state == RunState::Finished)
    {
        return Standing::Finished;
    }
    match queued.get(&i) {
        Some(true) => return Standing::Running,
        Some(false) => return Standing::Pending,
        None => {}
    }
    match status.map(|s| s.state) {
        Some(RunState::Failed) => {
            let log = dir
                .join(critic::sweep::LOGS_DIR)
                .join(format!("{}.log", run.name));
            Standing::Failed(super::sweep::tail(&log, 4))
        }
        Some(_) => Standing::Stopped,
        None => Standing::Missing,
    }
}

/// Single-quotes `s` for bash.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The batch script of one job array over the runs `indices` of the sweep in `dir`.
fn script(
    dir: &Path,
    exe: &Path,
    indices: &[usize],
    args: &SlurmArgs,
    venv: Option<&Path>,
) -> String {
    let list: Vec<String> = indices.iter().map(usize::to_string).collect();
    let throttle = args.max_running.map_or(String::new(), |n| format!("%{n}"));
    let logs = dir.join(critic::sweep::LOGS_DIR);
    let mut s = String::from("#!/usr/bin/env bash\n");
    s +=
        "# Written by `critic sweep --launcher slurm`: a task per run of the sweep folder below.\n";
    s += "# Edit it and submit it by hand with `sbatch` if you like.\n";
    s += "#SBATCH --job-name=critic-sweep\n";
    s += &format!("#SBATCH --array={}{throttle}\n", list.join(","));
    s += &format!("#SBATCH --cpus-per-task={}\n", args.cpus_per_task);
    if let Some(t) = &args.time {
        s += &format!("#SBATCH --time={t}\n");
    }
    if let Some(p) = &args.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    s += "#SBATCH --requeue\n#SBATCH --open-mode=append\n";
    s += &format!("#SBATCH --signal=B:TERM@{}\n", args.signal_lead);
    s += &format!("#SBATCH --output={}/slurm-%A_%a.out\n", logs.display());
    for a in &args.sbatch_args {
        s += &format!("#SBATCH {a}\n");
    }
    s += &format!(
        r#"
# Slurm's signal can come at any moment, even while this script or the run is starting (Slurm
# sends it up to 30 s early), so it is trapped before the run starts. The run takes SIGUSR1 as
# one request to checkpoint and stop, however often it comes; it ignores SIGUSR1 until its
# handler is in place, so the request is repeated every half second until the run has gone (a
# SIGTERM that Slurm also sends the run never counts as a second, "quit now" request).
signalled=0
trap 'signalled=1' TERM
trap '' USR1
{exe} sweep-task {dir} "$SLURM_ARRAY_TASK_ID" --threads {threads}{venv} &
child=$!
code=
while [ "$signalled" = 0 ]; do
    wait "$child"
    if ! kill -0 "$child" 2>/dev/null; then
        wait "$child"
        code=$?
        break
    fi
done
if [ -z "$code" ]; then
    while kill -0 "$child" 2>/dev/null; do
        kill -USR1 "$child" 2>/dev/null
        sleep 0.5
    done
    wait "$child"
    code=$?
fi
# A time limit, a preemption or a `scancel --signal=TERM`: the run saved a checkpoint and
# exited 130 (or a SIGTERM of Slurm's own ended it before it could take signals, 143, with its
# latest checkpoint in place); requeue this task to resume it.
if [ "$signalled" = 1 ] && {{ [ "$code" = 130 ] || [ "$code" = 143 ]; }}; then
    scontrol requeue "${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"
fi
exit "$code"
"#,
        exe = quote(&exe.display().to_string()),
        dir = quote(&dir.display().to_string()),
        threads = args.cpus_per_task,
        venv = venv.map_or(String::new(), |v| format!(
            " --python-venv {}",
            quote(
                &std::path::absolute(v)
                    .unwrap_or(v.to_path_buf())
                    .display()
                    .to_string()
            )
        ))
    );
    s
}

/// Prints where each run of the sweep in `dir` stands (from its `status.json` and Slurm's
/// queue); returns the runs that are neither finished nor queued.
pub fn report(dir: &Path, manifest: &Manifest, args: &SlurmArgs) -> Result<Vec<usize>> {
    let queued = queued_tasks(&manifest.slurm_jobs, args.timeout())?;
    let mut todo = Vec::new();
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for (i, run) in manifest.runs.iter().enumerate() {
        let s = standing(dir, manifest, &queued, i);
        println!("{}  {}", run.name, s.label());
        *counts
            .entry(match s {
                Standing::Finished => "finished",
                Standing::Running => "running",
                Standing::Pending => "pending",
                Standing::Failed(_) => "failed",
                Standing::Stopped => "stopped",
                Standing::Missing => "missing",
            })
            .or_default() += 1;
        if !(s == Standing::Finished || s.queued()) {
            todo.push(i);
        }
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    eprintln!(
        "sweep {}: {} runs: {}",
        dir.display(),
        manifest.runs.len(),
        summary.join(", ")
    );
    Ok(todo)
}

/// Reports where each run of the sweep in `dir` stands and submits the runs that are neither
/// finished nor queued as one job array, recording its job id in the manifest.
pub fn submit(
    dir: &Path,
    manifest: &Manifest,
    args: &SlurmArgs,
    venv: Option<&Path>,
) -> Result<()> {
    let dir = &std::path::absolute(dir).context("cannot make the sweep folder's path absolute")?;
    if dir.to_str().is_none() {
        bail!(
            "the sweep folder {} has a path that is not UTF-8, which the batch script cannot \
             name; give --out a UTF-8 path for a Slurm sweep",
            dir.display()
        );
    }
    let todo = report(dir, manifest, args)?;
    if todo.is_empty() {
        eprintln!("nothing to submit: every run is finished or queued");
        return Ok(());
    }
    let exe = std::env::current_exe().context("cannot find the critic binary")?;
    let slurm_dir = dir.join("slurm");
    std::fs::create_dir_all(&slurm_dir)
        .with_context(|| format!("cannot create {}", slurm_dir.display()))?;
    let path = slurm_dir.join(format!("sweep-{}.sbatch", manifest.slurm_jobs.len() + 1));
    critic::run::checkpoint::write_durably(&path, script(dir, &exe, &todo, args, venv).as_bytes())?;
    let script_path = path.to_string_lossy();
    let out = run_slurm("sbatch", &["--parsable", &script_path], args.timeout())?;
    if !out.status.success() {
        bail!(
            "sbatch refused {}: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let job_id = text
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    if job_id.is_empty() || !job_id.bytes().all(|b| b.is_ascii_digit()) {
        bail!("sbatch printed {text:?}, not a job id");
    }
    let mut manifest = manifest.clone();
    manifest.slurm_jobs.push(SlurmJob {
        job_id: job_id.clone(),
        runs: todo.clone(),
        script: format!("slurm/{}", path.file_name().unwrap().to_string_lossy()),
    });
    let json = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
    let manifest_path = dir.join(MANIFEST_FILE);
    let recorded = critic::fault::io_point("submitted-manifest-write")
        .map_err(|e| {
            anyhow::Error::new(e).context(format!("cannot write {}", manifest_path.display()))
        })
        .and_then(|()| {
            Ok(critic::run::checkpoint::write_durably(
                &manifest_path,
                json.as_bytes(),
            )?)
        });
    if let Err(e) = recorded {
        // A job the manifest does not name would be submitted again by the next rerun, and
        // its runs trained twice: cancel it.
        let cancelled =
            run_slurm("scancel", &[&job_id], args.timeout()).is_ok_and(|o| o.status.success());
        let what = if cancelled {
            format!("job {job_id} was cancelled, so nothing is queued twice")
        } else {
            format!(
                "cancelling job {job_id} failed too: cancel it by hand (scancel {job_id}) \
                 before you rerun, or its runs are submitted twice"
            )
        };
        return Err(e.context(format!(
            "sbatch submitted job {job_id}, but it could not be recorded in {}; {what}",
            manifest_path.display()
        )));
    }
    println!(
        "submitted job {job_id}: {} tasks ({}); rerun this command to see where they stand",
        todo.len(),
        path.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_read_as_sbatch_reads_them() {
        let secs = |t: &str| time_limit_seconds(t).unwrap();
        assert_eq!(secs("1"), Some(60));
        assert_eq!(secs("90:30"), Some(5430));
        assert_eq!(secs("4:00:00"), Some(14400));
        assert_eq!(secs("2-12"), Some(2 * 86400 + 12 * 3600));
        assert_eq!(secs("1-0:30"), Some(86400 + 1800));
        assert_eq!(secs("1-00:00:10"), Some(86410));
        assert_eq!(secs("UNLIMITED"), None);
        for bad in ["", "1h", "1:2:3:4", "-5", "1-", "1-2:3:4:5", "a:b"] {
            let e = time_limit_seconds(bad).unwrap_err().to_string();
            assert!(e.contains("not a Slurm time limit"), "{bad}: {e}");
        }
    }
}
