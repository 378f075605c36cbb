//! `critic sweep` and `critic plot` as a user runs them: a grid of tiny runs on a pure-Rust env,
//! an interrupted sweep that is rerun, and clear errors for bad input.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod binary;
use binary::critic;

/// Tiny CartPole runs: batches of 16 x 32 steps, 4 iterations, an evaluation every 2.
const TINY: [&str; 8] = [
    "--envs",
    "CartPole-v1",
    "--total-steps",
    "2048",
    "--set",
    "num_steps=32",
    "--set",
    "eval_every=1024",
];

fn manifest(dir: &Path) -> critic::sweep::Manifest {
    let text = std::fs::read_to_string(dir.join("sweep.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn state(run_dir: &Path) -> Option<critic::run::RunState> {
    critic::run::read_status(run_dir).map(|s| s.state)
}

#[test]
fn a_sweep_of_six_runs_writes_its_manifest_run_folders_and_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sw");
    let mut args = vec!["sweep", "--algos", "vpg:1,vpg:5,ppo", "--seeds", "1-2"];
    args.extend(TINY);
    args.extend([
        "--set",
        "eval_episodes=2",
        "--jobs",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    // A dry run lists the runs and creates nothing.
    let mut dry = args.clone();
    dry.push("--dry-run");
    let (code, stdout, stderr) = critic(&dry);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("ppo-CartPole-v1-seed2  2048 env steps  to start"),
        "{stdout}"
    );
    assert!(stdout.contains("6 runs into"), "{stdout}");
    assert!(!dir.exists());

    let (code, stdout, stderr) = critic(&args);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stderr.contains("6 runs (0 finished, 6 to run), 2 at once with one thread each"),
        "{stderr}"
    );
    let m = manifest(&dir);
    let names: Vec<&str> = m.runs.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "vpg1-CartPole-v1-seed1",
            "vpg5-CartPole-v1-seed1",
            "ppo-CartPole-v1-seed1",
            "vpg1-CartPole-v1-seed2",
            "vpg5-CartPole-v1-seed2",
            "ppo-CartPole-v1-seed2",
        ]
    );
    for run in &m.runs {
        let run_dir = dir.join(&run.dir);
        assert_eq!(
            state(&run_dir),
            Some(critic::run::RunState::Finished),
            "{}",
            run.name
        );
        let config = critic::TrainConfig::load(&run_dir.join("config.toml")).unwrap();
        assert_eq!(
            (config.num_steps, config.total_steps, config.eval_episodes),
            (32, 2048, 2)
        );
        assert_eq!(config.seed, run.seed);
        assert!(
            stderr.contains(&format!("{}: finished 2048 steps", run.name)),
            "{stderr}"
        );
        assert!(dir.join("logs").join(format!("{}.log", run.name)).is_file());
    }
    for (name, _) in critic::results::figure_names() {
        for ext in ["png", "svg"] {
            let f = dir.join("plots").join(format!("{name}.{ext}"));
            assert!(
                std::fs::metadata(&f).unwrap().len() > 1000,
                "{}",
                f.display()
            );
        }
    }
    // The evaluation figure has a line per setting, labelled with its seeds.
    let svg = std::fs::read_to_string(dir.join("plots/eval_return.svg")).unwrap();
    for label in ["VPG-1 (2 seeds)", "VPG-5 (2 seeds)", "PPO (2 seeds)"] {
        assert!(svg.contains(label), "no `{label}` in eval_return.svg");
    }
    let summary = std::fs::read_to_string(dir.join("plots/summary.md")).unwrap();
    for label in ["| VPG-1 |", "| VPG-5 |", "| PPO |"] {
        let row = summary.lines().find(|l| l.starts_with(label)).unwrap();
        assert!(row.ends_with("(2) |"), "{row}");
    }
    assert!(
        stdout.contains("plotted 6 runs (3 settings on 1 envs)"),
        "{stdout}"
    );

    // The same command again finds every run finished and starts none.
    let (code, _, stderr) = critic(&args);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("6 runs (6 finished, 0 to run)"), "{stderr}");

    // Another grid in the same folder is refused.
    let mut other = args.clone();
    other[4] = "1-3";
    let (code, _, stderr) = critic(&other);
    assert_ne!(code, 0);
    assert!(stderr.contains("holds another sweep"), "{stderr}");

    // `critic plot` on run folders directly, into a folder of one's choosing.
    let out = tmp.path().join("figs");
    let (code, stdout, stderr) = critic(&[
        "plot",
        dir.join("runs/vpg1-CartPole-v1-seed1").to_str().unwrap(),
        dir.join("runs/vpg1-CartPole-v1-seed2").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("plotted 2 runs (1 settings on 1 envs)"),
        "{stdout}"
    );
    assert!(out.join("eval_return.png").is_file() && out.join("summary.md").is_file());
}

#[test]
fn an_interrupted_sweep_reruns_only_what_is_left() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sw");
    let out = dir.to_str().unwrap().to_string();
    // Three runs one after the other; the second is long enough to interrupt.
    let args = [
        "sweep",
        "--envs",
        "CartPole-v1",
        "--algos",
        "vpg:1",
        "--seeds",
        "1-3",
        "--total-steps",
        "200000",
        "--set",
        "num_steps=8",
        "--jobs",
        "1",
        "--no-plot",
        "--out",
        &out,
    ];
    let first = dir.join("runs/vpg1-CartPole-v1-seed1");
    let second = dir.join("runs/vpg1-CartPole-v1-seed2");
    // Interrupt once the first run has finished and the second has logged a few rows.
    let mut child = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(600);
    while !(state(&first) == Some(critic::run::RunState::Finished)
        && std::fs::read_to_string(second.join("progress.csv"))
            .is_ok_and(|t| t.lines().count() > 3))
    {
        assert!(
            Instant::now() < deadline,
            "the sweep did not get to its second run"
        );
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended early");
        std::thread::sleep(Duration::from_millis(50));
    }
    let first_csv = std::fs::read(first.join("progress.csv")).unwrap();
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(
        stderr.contains("stopped vpg1-CartPole-v1-seed2"),
        "{stderr}"
    );
    assert!(
        stderr.contains("1 of 3 runs finished, 1 stopped with a checkpoint, 1 not started"),
        "{stderr}"
    );
    assert_eq!(state(&second), Some(critic::run::RunState::Stopped));
    // The line names where the run's checkpoint is, not the steps its CSV shows.
    let at = critic::run::read_status(&second)
        .unwrap()
        .checkpoint_env_steps;
    assert!(
        stderr.contains(&format!(
            "stopped vpg1-CartPole-v1-seed2 with a checkpoint at {at} env steps"
        )),
        "{stderr}"
    );
    assert!(!dir.join("runs/vpg1-CartPole-v1-seed3").exists());
    // Plotting a sweep that is not done: the finished runs, saying which were left out.
    let plots = tmp.path().join("plots");
    let (code, _, stderr) = critic(&["plot", &out, "--out", plots.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("plotting the 1 finished runs; left out 1 that have not finished"),
        "{stderr}"
    );

    let (code, stdout, stderr) = critic(&args);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stderr.contains("3 runs (1 finished, 2 to run)"), "{stderr}");
    assert!(
        !stderr.contains("vpg1-CartPole-v1-seed1: finished"),
        "{stderr}"
    );
    assert!(
        stderr.contains("[2/3] vpg1-CartPole-v1-seed2: finished"),
        "{stderr}"
    );
    assert!(
        stderr.contains("[3/3] vpg1-CartPole-v1-seed3: finished"),
        "{stderr}"
    );
    // The finished run was left alone; the stopped one was resumed, not restarted.
    assert_eq!(
        std::fs::read(first.join("progress.csv")).unwrap(),
        first_csv
    );
    let log = std::fs::read_to_string(dir.join("logs/vpg1-CartPole-v1-seed2.log")).unwrap();
    assert!(log.contains("resuming"), "{log}");
    for seed in 1..=3 {
        let d = dir.join(format!("runs/vpg1-CartPole-v1-seed{seed}"));
        assert_eq!(state(&d), Some(critic::run::RunState::Finished));
    }
}

#[test]
fn bad_sweep_and_plot_input_gets_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sw");
    let out = out.to_str().unwrap();
    let cases: [(&[&str], &str); 7] = [
        (
            &[
                "sweep",
                "--envs",
                "CartPole-v1",
                "--algos",
                "vpg:1",
                "--set",
                "gae_lamda=1",
                "--out",
                out,
            ],
            "unknown config key `gae_lamda`",
        ),
        (
            &[
                "sweep",
                "--envs",
                "CartPole-v1",
                "--algos",
                "a2c",
                "--out",
                out,
            ],
            "unknown setting `a2c`",
        ),
        (
            &[
                "sweep",
                "--envs",
                "CartPole-v1",
                "--algos",
                "vpg",
                "--seeds",
                "5-1",
                "--out",
                out,
            ],
            "runs backwards",
        ),
        (
            &["sweep", "--envs", "CartPol", "--algos", "vpg", "--out", out],
            "CartPol",
        ),
        (
            &[
                "sweep",
                "--envs",
                "CartPole-v1",
                "--algos",
                "vpg",
                "--set",
                "gae_lambda=3",
                "--out",
                out,
            ],
            "gae_lambda",
        ),
        (&["plot", "/nonexistent/folder"], "is not a folder"),
        (&["plot", tmp.path().to_str().unwrap()], "holds no runs"),
    ];
    for (args, expected) in cases {
        let (code, stdout, stderr) = critic(args);
        assert_ne!(code, 0, "{args:?}: {stdout}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

/// A sweep whose runs last long enough to be killed mid-way: CartPole VPG-50, 2M env steps
/// each, two at once, into `out`.
fn long_sweep_command(out: &Path) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
    cmd.args([
        "sweep",
        "--envs",
        "CartPole-v1",
        "--algos",
        "vpg:50",
        "--seeds",
        "1-2",
    ])
    .args([
        "--total-steps",
        "2000000",
        "--set",
        "checkpoint_every=1000000",
    ])
    .args(["--jobs", "2", "--no-plot", "--out", out.to_str().unwrap()]);
    cmd
}

/// [`long_sweep_command`], started.
fn long_sweep(out: &Path) -> std::process::Child {
    long_sweep_command(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The run folders of the sweep in `out` once each has logged `rows` iterations.
fn wait_for_rows(out: &Path, rows: usize) -> Vec<std::path::PathBuf> {
    let start = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(out.join("sweep.json")) {
            let m: critic::sweep::Manifest = serde_json::from_str(&text).unwrap();
            let dirs: Vec<_> = m.runs.iter().map(|r| out.join(&r.dir)).collect();
            let logged = |d: &Path| {
                std::fs::read_to_string(d.join("progress.csv")).map_or(0, |t| t.lines().count())
            };
            if dirs.iter().all(|d| logged(d) > rows) {
                return dirs;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the runs did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_sweep_stops_each_run_once_with_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("swk");
    let mut sweep = long_sweep(&out);
    let runs = wait_for_rows(&out, 3);
    sweep.kill().unwrap(); // SIGKILL: the sweep has no chance to pass anything on
    sweep.wait().unwrap();
    for run in &runs {
        let start = Instant::now();
        while state(run) == Some(critic::run::RunState::Running) || critic::run::is_locked(run) {
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "{run:?} did not stop"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let status = critic::run::read_status(run).unwrap();
        let log = std::fs::read_to_string(out.join("logs").join(format!(
            "{}.log",
            run.file_name().unwrap().to_str().unwrap()
        )))
        .unwrap_or_default();
        assert_eq!(
            status.state,
            critic::run::RunState::Stopped,
            "{run:?}: {log}"
        );
        assert!(!log.contains("interrupted twice"), "{log}");
        // The checkpoint is at the last logged iteration: nothing trained was lost.
        let rows = std::fs::read_to_string(run.join("progress.csv")).unwrap();
        assert_eq!(
            status.checkpoint_iteration as usize,
            rows.lines().count() - 1
        );
        assert!(status.checkpoint_iteration >= 3);
    }
}

#[test]
fn a_second_sweep_on_a_folder_in_use_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sw");
    let mut first = long_sweep(&out);
    wait_for_rows(&out, 1);
    let started = Instant::now();
    let second = long_sweep_command(&out).output().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "{err}");
    assert!(
        err.contains("in use by another critic sweep") && err.contains(&first.id().to_string()),
        "{err}"
    );
    assert!(started.elapsed() < Duration::from_secs(30));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(first.id() as i32, libc::SIGINT) };
    let status = first.wait().unwrap();
    assert_eq!(status.code(), Some(130));
}

#[test]
fn sweep_task_runs_one_run_by_index_and_does_nothing_for_a_finished_one() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sw");
    let out = dir.to_str().unwrap();
    let mut args = vec![
        "sweep",
        "--algos",
        "vpg:300",
        "--seeds",
        "1-2",
        "--no-plot",
        "--out",
        out,
    ];
    args.extend(TINY);
    // The grid's folder, without running anything: a dry run of the Slurm launcher needs no
    // Slurm while no job was submitted.
    let (code, _, stderr) = critic(&[&args[..], &["--jobs", "1"]].concat());
    assert_eq!(code, 0, "{stderr}");
    let run0 = dir.join(&manifest(&dir).runs[0].dir);
    std::fs::remove_dir_all(&run0).unwrap();
    // Task 0 trains its run again from the start, as a Slurm task would.
    let (code, _, stderr) = critic(&["sweep-task", out, "0"]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(state(&run0), Some(critic::run::RunState::Finished));
    let (code, stdout, _) = critic(&["sweep-task", out, "0"]);
    assert!(
        code == 0 && stdout.contains("finished; nothing to do"),
        "{stdout}"
    );
    let (code, _, stderr) = critic(&["sweep-task", out, "7"]);
    assert!(
        code != 0 && stderr.contains("has 2 runs (0 to 1); there is no run 7"),
        "{stderr}"
    );
    let (code, stdout, stderr) =
        critic(&[&args[..], &["--launcher", "slurm", "--dry-run"]].concat());
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(stdout.matches("  finished").count(), 2, "{stdout}");
    // A signal lead that leaves a task no time to train is refused before anything is written.
    let (code, _, stderr) = critic(
        &[
            &args[..],
            &["--launcher", "slurm", "--time", "1", "--signal-lead", "60"],
        ]
        .concat(),
    );
    assert!(
        code == 2 || code == 1,
        "a signal lead of the whole time limit was taken: {stderr}"
    );
    assert!(
        stderr.contains("--signal-lead 60 is not shorter than --time 1 (60 s)"),
        "{stderr}"
    );
    let (code, _, stderr) = critic(
        &[
            &args[..],
            &[
                "--launcher",
                "slurm",
                "--time",
                "1:30",
                "--signal-lead",
                "70",
                "--dry-run",
            ],
        ]
        .concat(),
    );
    assert!(
        code == 0 && stderr.contains("may come as a task starts"),
        "{stderr}"
    );
}

/// The pids of the processes `pid` started that are still there.
fn children_of(pid: u32) -> Vec<i32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .map(|p| p.parse().unwrap())
        .collect()
}

/// `systemctl stop`, `pkill critic` and a shutdown send SIGTERM to a sweep and its runs at once,
/// and `timeout` sends the sweep a second one (to it, then to its group). Every run still stops
/// once, with a checkpoint at its last logged row: its work is kept.
#[test]
fn sigterm_to_a_sweep_and_its_runs_together_keeps_every_runs_work() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sw");
    let out = dir.to_str().unwrap().to_string();
    let args = [
        "sweep",
        "--envs",
        "CartPole-v1",
        "--algos",
        "vpg:300",
        "--seeds",
        "1-2",
        "--total-steps",
        "200000",
        "--set",
        "num_steps=8",
        "--jobs",
        "2",
        "--no-plot",
        "--out",
        &out,
    ];
    let runs = [1, 2].map(|s| dir.join(format!("runs/vpg300-CartPole-v1-seed{s}")));
    let rows = |run: &Path| {
        std::fs::read_to_string(run.join("progress.csv")).map_or(0, |t| t.lines().count())
    };
    let child = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    while !runs.iter().all(|r| rows(r) > 3) {
        assert!(Instant::now() < deadline, "the runs did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let sweep = child.id() as i32;
    let run_pids = children_of(child.id());
    assert_eq!(run_pids.len(), 2, "{run_pids:?}");
    // SAFETY: signalling our own child and its children, which it has not reaped. The signals
    // come a little apart, as from another process, so that none is merged into another; the
    // runs' iterations (300 value steps) are long enough to be under way throughout.
    let pause = || std::thread::sleep(Duration::from_millis(20));
    unsafe {
        libc::kill(sweep, libc::SIGTERM);
        pause();
        for &p in &run_pids {
            libc::kill(p, libc::SIGTERM);
        }
        pause();
        libc::kill(sweep, libc::SIGTERM);
    }
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    for run in &runs {
        let status = critic::run::read_status(run).unwrap();
        assert_eq!(status.state, critic::run::RunState::Stopped, "{stderr}");
        assert_eq!(
            status.checkpoint_iteration,
            rows(run) as u64 - 1,
            "{}: the checkpoint is not at the last logged row: {stderr}",
            run.display()
        );
        let log = std::fs::read_to_string(dir.join("logs").join(format!(
            "{}.log",
            run.file_name().unwrap().to_str().unwrap()
        )))
        .unwrap();
        assert!(!log.contains("interrupted twice"), "{log}");
    }
}

/// Stand-ins for Slurm's commands in `dir`, for the failures a real cluster cannot be made to
/// show on demand (tests/slurm.rs runs the launcher against a real one): `sbatch` prints job
/// 4242 and `scancel` succeeds, each appending its arguments to `dir/calls`; `squeue` fails,
/// hangs or lists nothing as the file `dir/squeue` says.
fn failing_slurm(dir: &Path) -> std::path::PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let calls = dir.join("calls");
    let mode = dir.join("squeue");
    std::fs::write(&mode, "empty").unwrap();
    let scripts = [
        (
            "sbatch",
            format!("echo \"sbatch $*\" >> '{}'\necho 4242", calls.display()),
        ),
        (
            "scancel",
            format!("echo \"scancel $*\" >> '{}'", calls.display()),
        ),
        (
            "squeue",
            format!(
                "case $(cat '{}') in\n  fail) echo 'squeue: error: Unable to contact slurm \
                 controller (connect failure)' >&2; exit 1 ;;\n  hang) exec sleep 600 ;;\nesac",
                mode.display()
            ),
        ),
    ];
    for (name, body) in scripts {
        let path = bin.join(name);
        std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    bin
}

/// The arguments of a tiny VPG-5 sweep into `out` with `--launcher slurm`.
fn slurm_sweep(out: &Path, seeds: &str) -> Vec<String> {
    let mut args: Vec<String> = ["sweep", "--algos", "vpg:5", "--seeds", seeds, "--no-plot"]
        .iter()
        .chain(&["--launcher", "slurm", "--out"])
        .map(|s| s.to_string())
        .collect();
    args.push(out.to_str().unwrap().to_string());
    args.extend(TINY.iter().map(|s| s.to_string()));
    args
}

/// `critic ARGS` with the Slurm commands of `bin` first on PATH, and `fault` as CRITIC_FAULT.
fn critic_with_slurm(bin: &Path, fault: Option<&str>, args: &[&str]) -> (i32, String) {
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap());
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
    cmd.args(args).env("PATH", path);
    match fault {
        Some(f) => cmd.env(critic::fault::FAULT_ENV_VAR, f),
        None => cmd.env_remove(critic::fault::FAULT_ENV_VAR),
    };
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn a_failing_or_hanging_squeue_submits_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = failing_slurm(tmp.path());
    let out = tmp.path().join("sweep");
    let args = slurm_sweep(&out, "1-2");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, err) = critic_with_slurm(&bin, None, &args);
    assert_eq!(code, 0, "{err}");
    assert_eq!(manifest(&out).slurm_jobs.len(), 1);
    let submissions = || {
        std::fs::read_to_string(tmp.path().join("calls"))
            .unwrap()
            .lines()
            .filter(|l| l.starts_with("sbatch "))
            .count()
    };
    assert_eq!(submissions(), 1);

    // squeue fails: the runs of job 4242 may be running, so nothing is submitted again.
    std::fs::write(tmp.path().join("squeue"), "fail").unwrap();
    let (code, err) = critic_with_slurm(&bin, None, &args);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("squeue failed")
            && err.contains("Unable to contact")
            && err.contains("nothing was submitted"),
        "{err}"
    );
    assert_eq!(
        submissions(),
        1,
        "a failing squeue led to a second submission"
    );

    // squeue hangs: given up after --slurm-timeout, nothing submitted.
    std::fs::write(tmp.path().join("squeue"), "hang").unwrap();
    let started = Instant::now();
    let (code, err) =
        critic_with_slurm(&bin, None, &[&args[..], &["--slurm-timeout", "2"]].concat());
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("did not answer within 2 s") && err.contains("nothing was submitted"),
        "{err}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "waited {:?}",
        started.elapsed()
    );
    assert_eq!(submissions(), 1);
}

#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_job_the_manifest_cannot_record_is_cancelled() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = failing_slurm(tmp.path());
    let out = tmp.path().join("sweep");
    let args = slurm_sweep(&out, "1");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, err) = critic_with_slurm(&bin, Some("submitted-manifest-write:1:ENOSPC"), &args);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("sbatch submitted job 4242")
            && err.contains("was cancelled")
            && err.contains("No space left on device"),
        "{err}"
    );
    let calls = std::fs::read_to_string(tmp.path().join("calls")).unwrap();
    assert!(calls.contains("scancel 4242"), "{calls}");
    assert!(manifest(&out).slurm_jobs.is_empty());
    // A rerun submits the runs (once).
    let (code, err) = critic_with_slurm(&bin, None, &args);
    assert_eq!(code, 0, "{err}");
    assert_eq!(manifest(&out).slurm_jobs.len(), 1);
}

#[test]
fn plot_says_what_it_cannot_read_and_what_it_left_out() {
    let tmp = tempfile::tempdir().unwrap();
    let train = |name: &str| {
        let dir = tmp.path().join("runs").join(name);
        let (code, _, err) = critic(&[
            "--algo",
            "vpg",
            "--value-steps",
            "5",
            "--env",
            "CartPole-v1",
            "--total-steps",
            "4096",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        dir
    };
    let good = train("good");
    let runs = tmp.path().join("runs");
    let figures = tmp.path().join("figures");
    let plot = || {
        critic(&[
            "plot",
            runs.to_str().unwrap(),
            "--out",
            figures.to_str().unwrap(),
        ])
    };
    // A row with a field missing is left out, and named, never read into other columns.
    let csv = good.join("progress.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let cut = lines[1].rfind(',').unwrap();
    lines[1].truncate(cut);
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let (code, _, err) = plot();
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("progress.csv rows 1 do not have the header's number of fields"),
        "{err}"
    );
    // An emptied config.toml is an error that names it, never a run of the defaults' env.
    let broken = train("broken");
    std::fs::write(broken.join("config.toml"), "").unwrap();
    let (code, _, err) = plot();
    assert_ne!(code, 0, "an empty config.toml was plotted");
    assert!(
        err.contains("config.toml") && err.contains("has no `"),
        "{err}"
    );
    std::fs::remove_dir_all(&broken).unwrap();
    // With no run finished, the figures say so.
    let status = good.join("status.json");
    let text = std::fs::read_to_string(&status).unwrap();
    std::fs::write(&status, text.replace("\"finished\"", "\"stopped\"")).unwrap();
    let (code, _, err) = plot();
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("none of the 1 runs has finished"), "{err}");
}

#[test]
fn sweep_and_plot_take_a_folder_whose_name_is_not_utf8() {
    use std::os::unix::ffi::OsStrExt;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp
        .path()
        .join(std::ffi::OsStr::from_bytes(b"caf\xe9-sweep"));
    let run = |args: &[&std::ffi::OsStr]| {
        let o = Command::new(env!("CARGO_BIN_EXE_critic"))
            .args(args)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let mut args: Vec<&std::ffi::OsStr> =
        ["sweep", "--algos", "vpg:5", "--seeds", "1", "--jobs", "1"]
            .iter()
            .map(std::ffi::OsStr::new)
            .collect();
    args.extend(TINY.iter().map(std::ffi::OsStr::new));
    args.extend([std::ffi::OsStr::new("--out"), out.as_os_str()]);
    let (code, err) = run(&args);
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = run(&[std::ffi::OsStr::new("plot"), out.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.join("plots").join("summary.md").is_file());
}

#[test]
fn a_run_folder_deleted_mid_sweep_stays_gone_and_a_rerun_trains_it_again() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let args = [
        "sweep",
        "--envs",
        "CartPole-v1",
        "--algos",
        "vpg:50",
        "--seeds",
        "1",
        "--total-steps",
        "400000",
        "--set",
        "checkpoint_every=4096",
        "--jobs",
        "1",
        "--no-plot",
        "--out",
        out.to_str().unwrap(),
    ];
    let mut sweep = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run = wait_for_rows(&out, 2).remove(0);
    // The run may write a file while the folder goes: remove until it is gone.
    while run.exists() {
        let _ = std::fs::remove_dir_all(&run);
    }
    let status = sweep.wait().unwrap();
    assert!(!status.success(), "the sweep says nothing of the lost run");
    // Nothing brought the folder back as a half folder without its config.
    assert!(
        !run.exists(),
        "{:?}",
        std::fs::read_dir(&run).map(|d| d.count())
    );
    let (code, _, err) = critic(&args);
    assert_eq!(code, 0, "{err}");
    assert_eq!(state(&run), Some(critic::run::RunState::Finished));
}

#[test]
fn a_run_stopped_by_a_signal_of_its_own_is_reported_stopped_not_failed() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("own");
    let out = dir.to_str().unwrap().to_string();
    let args = [
        "sweep",
        "--envs",
        "CartPole-v1",
        "--algos",
        "vpg:300",
        "--seeds",
        "1",
        "--total-steps",
        "200000",
        "--set",
        "num_steps=8",
        "--jobs",
        "1",
        "--no-plot",
        "--out",
        &out,
    ];
    let run = dir.join("runs/vpg300-CartPole-v1-seed1");
    let child = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let rows =
        || std::fs::read_to_string(run.join("progress.csv")).map_or(0, |t| t.lines().count());
    let deadline = Instant::now() + Duration::from_secs(300);
    while rows() <= 3 {
        assert!(Instant::now() < deadline, "the run did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pids = children_of(child.id());
    assert_eq!(pids.len(), 1, "{pids:?}");
    // SAFETY: signalling a child of our child that it has not reaped.
    unsafe {
        libc::kill(pids[0], libc::SIGTERM);
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(
        err.contains("(by a signal sent to it) with a checkpoint at") && !err.contains("FAILED"),
        "{err}"
    );
    assert_eq!(state(&run), Some(critic::run::RunState::Stopped));
}
