//! `critic sweep --launcher slurm` against a real Slurm: `scripts/slurm-test.sh` starts a
//! one-node cluster and runs these tests with `SLURM_CONF` set. They need that cluster, so they
//! are `#[ignore]`d in a plain `cargo test`; run with `--ignored` and no `SLURM_CONF`, they fail.
//!
//! Each compares a sweep's runs through Slurm with the same grid run by the local launcher:
//! `progress.csv` rows (timing columns aside) and checkpoint files must be equal, also for a
//! task cancelled with SIGTERM and requeued, and for one stopped by its time limit.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Makes sure a test cluster is there.
///
/// # Panics
/// Without `SLURM_CONF`, saying how to start one.
fn cluster() {
    assert!(
        std::env::var_os("SLURM_CONF").is_some(),
        "no SLURM_CONF: run bash scripts/slurm-test.sh, which starts a one-node cluster and runs \
         these tests against it"
    );
}

fn critic(args: &[&str]) -> (bool, String, String) {
    critic_with(Command::new(env!("CARGO_BIN_EXE_critic")).args(args))
}

/// Runs `command`: whether it succeeded, its stdout and its stderr.
fn critic_with(command: &mut Command) -> (bool, String, String) {
    let out = command.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn slurm(program: &str, args: &[&str]) -> String {
    let out = Command::new(program).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{program} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into()
}

fn manifest(dir: &Path) -> critic::sweep::Manifest {
    serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap()
}

/// Waits until Slurm holds no task of the sweep in `dir`'s jobs.
fn wait_for_jobs(dir: &Path, timeout: Duration) {
    let ids: Vec<String> = manifest(dir)
        .slurm_jobs
        .iter()
        .map(|j| j.job_id.clone())
        .collect();
    let start = Instant::now();
    loop {
        let out = Command::new("squeue")
            .args(["-h", "-r", "-o", "%i %T", "-j", &ids.join(",")])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        if text.trim().is_empty() {
            return;
        }
        assert!(start.elapsed() < timeout, "Slurm still holds {text}");
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// The run folders of a sweep folder.
fn runs(dir: &Path) -> Vec<PathBuf> {
    manifest(dir)
        .runs
        .iter()
        .map(|r| dir.join(&r.dir))
        .collect()
}

/// Asserts that two run folders hold the same run: rows (timing columns aside) and the files
/// of their latest checkpoints.
fn assert_same_run(a: &Path, b: &Path) {
    let rows = |d: &Path| critic::run::progress::comparable_rows(&d.join("progress.csv")).unwrap();
    assert_eq!(
        rows(a),
        rows(b),
        "{a:?} and {b:?}: progress.csv rows differ"
    );
    let files = |d: &Path| {
        let ckpt = critic::run::checkpoint::latest(d)
            .unwrap()
            .expect("a checkpoint");
        let mut f: Vec<(String, Vec<u8>)> = std::fs::read_dir(&ckpt)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        f.sort();
        f
    };
    let (fa, fb) = (files(a), files(b));
    assert_eq!(fa.len(), fb.len());
    for ((name, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(x == y, "{a:?} and {b:?}: checkpoint file {name} differs");
    }
}

fn grid(out: &Path, algos: &str, seeds: &str, total: &str, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "sweep",
        "--envs",
        "CartPole-v1",
        "--algos",
        algos,
        "--seeds",
        seeds,
        "--total-steps",
        total,
        "--set",
        "num_steps=32",
        "--set",
        "checkpoint_every=16384",
        "--no-plot",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.push(out.to_str().unwrap().into());
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

fn run_sweep(args: &[String]) -> (bool, String, String) {
    critic(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// How long a paced run of 256 iterations lasts at the least: over the 60 s a time limit of two
/// minutes leaves before its signal.
const PACED_RUN: Duration = Duration::from_secs(90);

/// [`run_sweep`] with each iteration of its runs followed by a pause (`CRITIC_PACE_MS`, a
/// fault-injection build's), so that 256 iterations last [`PACED_RUN`]; Slurm passes the
/// variable on to the tasks.
fn run_paced_sweep(args: &[String]) -> (bool, String, String) {
    let pace = PACED_RUN.as_millis() / 256;
    critic_with(
        Command::new(env!("CARGO_BIN_EXE_critic"))
            .args(args)
            .env(critic::fault::PACE_ENV_VAR, pace.to_string()),
    )
}

#[test]
#[ignore = "needs a Slurm cluster: bash scripts/slurm-test.sh"]
fn a_grid_through_slurm_equals_the_local_grid_and_a_rerun_submits_nothing() {
    cluster();
    let tmp = tempfile::tempdir().unwrap();
    let (local, remote) = (tmp.path().join("local"), tmp.path().join("slurm"));
    let (ok, _, err) = run_sweep(&grid(
        &local,
        "vpg:1,vpg:50,ppo",
        "1-2",
        "4096",
        &["--jobs", "2"],
    ));
    assert!(ok, "{err}");
    let (ok, out, err) = run_sweep(&grid(
        &remote,
        "vpg:1,vpg:50,ppo",
        "1-2",
        "4096",
        &["--launcher", "slurm"],
    ));
    assert!(ok, "{out}{err}");
    assert!(
        out.contains("submitted job") && out.contains("6 tasks"),
        "{out}"
    );
    assert!(remote.join("slurm/sweep-1.sbatch").is_file());
    // A rerun while the tasks are queued submits nothing twice.
    let (ok, out, err) = run_sweep(&grid(
        &remote,
        "vpg:1,vpg:50,ppo",
        "1-2",
        "4096",
        &["--launcher", "slurm"],
    ));
    assert!(ok, "{out}{err}");
    wait_for_jobs(&remote, Duration::from_secs(300));
    for (a, b) in runs(&local).iter().zip(runs(&remote)) {
        assert_same_run(a, &b);
    }
    let (ok, out, err) = run_sweep(&grid(
        &remote,
        "vpg:1,vpg:50,ppo",
        "1-2",
        "4096",
        &["--launcher", "slurm"],
    ));
    assert!(
        ok && err.contains("6 finished") && err.contains("nothing to submit"),
        "{out}{err}"
    );
    assert!(
        manifest(&remote).slurm_jobs.len() <= 2,
        "a job was submitted twice"
    );
    // Logs are appended in the sweep folder.
    let m = manifest(&remote);
    let log = remote.join("logs").join(format!("{}.log", m.runs[0].name));
    assert!(std::fs::read_to_string(log).unwrap().contains("training"));
}

/// Where the run of `dir`'s first task stands: rows logged.
fn rows_logged(run: &Path) -> usize {
    std::fs::read_to_string(run.join("progress.csv"))
        .map_or(0, |t| t.lines().count().saturating_sub(1))
}

/// Waits until `cond` holds, up to `timeout`.
fn wait_until(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// What a sweep's first task did, for a failure message: Slurm's view of the task, the tail
/// of the run's log and of the task's Slurm output, and the run's status.
fn what_happened(dir: &Path, task: &str) -> String {
    let tail = |p: PathBuf| {
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| format!("({e})"));
        let lines: Vec<&str> = text.lines().collect();
        format!(
            "--- {}:\n{}",
            p.display(),
            lines[lines.len().saturating_sub(40)..].join("\n")
        )
    };
    let m = manifest(dir);
    let shown = Command::new("scontrol")
        .args(["show", "job", task])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).to_string())
        .unwrap_or_default();
    let mut out = format!("--- scontrol show job {task}:\n{shown}\n");
    out += &tail(dir.join("logs").join(format!("{}.log", m.runs[0].name)));
    for e in std::fs::read_dir(dir.join("logs")).unwrap().flatten() {
        if e.file_name().to_string_lossy().starts_with("slurm-") {
            out += "\n";
            out += &tail(e.path());
        }
    }
    out += "\n";
    out += &tail(dir.join(&m.runs[0].dir).join("status.json"));
    out
}

/// Brings a requeued task forward (Slurm holds a requeued job for about two minutes).
fn release(task: &str) {
    let _ = Command::new("scontrol")
        .args(["update", &format!("JobId={task}"), "StartTime=now"])
        .output();
}

#[test]
#[ignore = "needs a Slurm cluster: bash scripts/slurm-test.sh"]
fn a_task_cancelled_with_sigterm_or_past_its_time_limit_is_requeued_and_ends_as_if_uninterrupted() {
    cluster();
    let tmp = tempfile::tempdir().unwrap();
    // 256 iterations of 512 steps, a few seconds of training, which the runs through Slurm
    // stretch to PACED_RUN (CRITIC_PACE_MS): longer than what the time limit below leaves before
    // its signal, on any CPU, while the cores stay free for the rest of the suite.
    let budget = "131072";
    let local = tmp.path().join("local");
    let (ok, _, err) = run_sweep(&grid(&local, "vpg:50", "1", budget, &[]));
    assert!(ok, "{err}");

    // SIGTERM to every process of a running task: the run checkpoints, the task requeues itself.
    let cancelled = tmp.path().join("cancelled");
    let (ok, out, err) = run_paced_sweep(&grid(
        &cancelled,
        "vpg:50",
        "1",
        budget,
        &["--launcher", "slurm"],
    ));
    assert!(ok, "{out}{err}");
    let job = manifest(&cancelled).slurm_jobs[0].job_id.clone();
    let task = format!("{job}_0");
    let run = runs(&cancelled)[0].clone();
    wait_until("the task's first rows", Duration::from_secs(120), || {
        rows_logged(&run) > 2
    });
    slurm("scancel", &["--signal=TERM", "--full", &task]);
    // The run's log says it stopped with a checkpoint (its status may already say `running`
    // again: Slurm can restart a requeued task at once).
    let log = cancelled
        .join("logs")
        .join(format!("{}.log", manifest(&cancelled).runs[0].name));
    let logged = || std::fs::read_to_string(&log).unwrap_or_default();
    wait_until("the stop", Duration::from_secs(120), || {
        logged().contains("checkpoint saved")
    });
    assert!(!logged().contains("interrupted twice"), "{}", logged());
    std::thread::sleep(Duration::from_secs(2));
    release(&task);
    wait_for_jobs(&cancelled, Duration::from_secs(600));
    let restarts = slurm("scontrol", &["show", "job", &task]);
    assert!(
        restarts.contains("Restarts=1") || restarts.contains("Restarts=2"),
        "{restarts}"
    );
    assert_same_run(&runs(&local)[0], &run);

    // A time limit of two minutes and the signal 60 s before it (Slurm checks limits about
    // every 30 s and sends the signal up to 30 s early, so it comes 30 to 60 s after a start,
    // never while a task starts): a checkpoint, a requeue, and the run resumes to the same end.
    let limited = tmp.path().join("limited");
    let (ok, out, err) = run_paced_sweep(&grid(
        &limited,
        "vpg:50",
        "1",
        budget,
        &["--launcher", "slurm", "--time", "2", "--signal-lead", "60"],
    ));
    assert!(ok, "{out}{err}");
    let task = format!("{}_0", manifest(&limited).slurm_jobs[0].job_id);
    let run = runs(&limited)[0].clone();
    let deadline = Instant::now() + Duration::from_secs(900);
    while !critic::run::read_status(&run)
        .is_some_and(|s| s.state == critic::run::RunState::Finished)
    {
        assert!(
            Instant::now() < deadline,
            "the time-limited run did not finish\n{}",
            what_happened(&limited, &task)
        );
        release(&task);
        std::thread::sleep(Duration::from_secs(2));
    }
    wait_for_jobs(&limited, Duration::from_secs(120));
    let shown = slurm("scontrol", &["show", "job", &task]);
    assert!(
        !shown.contains("Restarts=0"),
        "the task was never requeued: {shown}"
    );
    assert_same_run(&runs(&local)[0], &run);
}

#[test]
#[ignore = "needs a Slurm cluster: bash scripts/slurm-test.sh"]
fn a_signal_to_the_batch_script_while_its_task_starts_is_not_lost() {
    cluster();
    let tmp = tempfile::tempdir().unwrap();
    let budget = "393216";
    let local = tmp.path().join("local");
    let (ok, _, err) = run_sweep(&grid(&local, "vpg:5", "1", budget, &[]));
    assert!(ok, "{err}");

    // The signal a time limit or a preemption sends the batch script may come as the task
    // starts: here as soon as the script has started the run, before the run can take signals.
    let early = tmp.path().join("early");
    let (ok, out, err) = run_sweep(&grid(
        &early,
        "vpg:5",
        "1",
        budget,
        &["--launcher", "slurm"],
    ));
    assert!(ok, "{out}{err}");
    let task = format!("{}_0", manifest(&early).slurm_jobs[0].job_id);
    // Slurm runs the batch script as `.../job<ID>/slurm_script`; it is signalled as soon as it
    // has a child, which is then in its first milliseconds.
    let since = Instant::now();
    let script = loop {
        let found = Command::new("pgrep")
            .args(["-f", "slurm_script"])
            .output()
            .unwrap();
        let shell = String::from_utf8_lossy(&found.stdout).trim().to_string();
        let children = std::fs::read_to_string(format!("/proc/{shell}/task/{shell}/children"));
        if children.is_ok_and(|c| !c.trim().is_empty()) {
            break shell;
        }
        assert!(
            since.elapsed() < Duration::from_secs(120),
            "the task never started"
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    assert!(
        Command::new("kill")
            .args(["-TERM", &script])
            .status()
            .unwrap()
            .success()
    );
    let run = runs(&early)[0].clone();
    let deadline = Instant::now() + Duration::from_secs(300);
    while !critic::run::read_status(&run)
        .is_some_and(|s| s.state == critic::run::RunState::Finished)
    {
        assert!(
            Instant::now() < deadline,
            "the run signalled as it started did not finish\n{}",
            what_happened(&early, &task)
        );
        release(&task);
        std::thread::sleep(Duration::from_secs(1));
    }
    wait_for_jobs(&early, Duration::from_secs(120));
    let shown = slurm("scontrol", &["show", "job", &task]);
    assert!(
        !shown.contains("Restarts=0"),
        "the task was never requeued: {shown}"
    );
    assert_same_run(&runs(&local)[0], &run);
}
