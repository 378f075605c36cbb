//! Resume: a run killed (SIGKILL at chosen points, also during a checkpoint write), stopped by
//! a signal, or stopped through the library, and then resumed, gives the same `progress.csv`
//! rows (timing columns aside) and byte-identical checkpoint files as the uninterrupted run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicBool, Ordering};

use critic::TrainConfig;

/// A short CartPole (or Pendulum) config that checkpoints every `checkpoint_iters` iterations.
fn config(env: &str, iterations: u64, checkpoint_iters: u64) -> TrainConfig {
    let mut c = TrainConfig::preset("vpg", env).unwrap();
    c.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 3 });
    c.num_envs = 4;
    c.num_steps = 64;
    c.total_steps = iterations * c.batch_size() as u64;
    c.checkpoint_every = checkpoint_iters * c.batch_size() as u64;
    c.eval_every = 2 * c.batch_size() as u64;
    c.eval_episodes = 1;
    c
}

/// The rows of `progress.csv` without the timing columns.
fn rows(run: &Path) -> Vec<String> {
    critic::run::progress::comparable_rows(&run.join("progress.csv")).unwrap()
}

/// The files of the latest checkpoint, by name.
fn checkpoint_files(run: &Path) -> Vec<(String, Vec<u8>)> {
    let dir = critic::run::checkpoint::latest(run)
        .unwrap()
        .expect("a checkpoint");
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

/// Asserts that two run folders hold the same run.
fn assert_same_run(a: &Path, b: &Path) {
    assert_eq!(rows(a), rows(b), "progress.csv rows differ");
    let (fa, fb) = (checkpoint_files(a), checkpoint_files(b));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fa), names(&fb));
    for ((name, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(x == y, "checkpoint file {name} differs");
    }
}

fn critic_cli(args: &[&str], fault: Option<&str>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
    cmd.args(args).env_remove(critic::fault::FAULT_ENV_VAR);
    if let Some(f) = fault {
        cmd.env(critic::fault::FAULT_ENV_VAR, f);
    }
    cmd.output().unwrap()
}

fn write_config(dir: &Path, config: &TrainConfig) -> PathBuf {
    let path = dir.join("config.toml");
    std::fs::write(&path, config.to_toml()).unwrap();
    path
}

fn killed(out: &Output) -> bool {
    use std::os::unix::process::ExitStatusExt;
    out.status.signal() == Some(9)
}

#[test]
fn a_stopped_run_resumed_through_the_library_is_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    for (env, every) in [("CartPole-v1", 1), ("Pendulum-v1", 3)] {
        let config = config(env, 7, every);
        let whole = dir.path().join(format!("{env}-whole"));
        critic::run(&config, &whole, &AtomicBool::new(false), |_, _| {}).unwrap();

        let parts = dir.path().join(format!("{env}-parts"));
        for stop_at in [2, 5] {
            let stop = AtomicBool::new(false);
            let go = |_: &critic::Trainer, s: &critic::IterationStats| {
                if s.iteration == stop_at {
                    stop.store(true, Ordering::SeqCst);
                }
            };
            let summary = if stop_at == 2 {
                critic::run(&config, &parts, &stop, go).unwrap()
            } else {
                critic::resume(&config, &parts, &stop, go).unwrap()
            };
            assert!(summary.stopped_early && summary.iterations == stop_at);
        }
        let summary = critic::resume(&config, &parts, &AtomicBool::new(false), |_, _| {}).unwrap();
        assert!(!summary.stopped_early && summary.iterations == 7);
        assert_same_run(&whole, &parts);
        let status = critic::run::read_status(&parts).unwrap();
        assert_eq!(status.state, critic::run::RunState::Finished);
    }
}

#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_run_killed_anywhere_and_resumed_is_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    for (env, every) in [("CartPole-v1", 1), ("Pendulum-v1", 2)] {
        let config = config(env, 8, every);
        let cfg = write_config(dir.path(), &config);
        let cfg = cfg.to_str().unwrap();
        let whole = dir.path().join(format!("{env}-whole"));
        let out = critic_cli(&["--config", cfg, "--out", whole.to_str().unwrap()], None);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );

        let parts = dir.path().join(format!("{env}-parts"));
        let p = parts.to_str().unwrap();
        // Kills: after the files of the 2nd checkpoint are written (before the rename), after
        // the rename of the next one (before `latest` switches), after a row is logged, and
        // once before the first checkpoint of a resume.
        let faults = [
            "checkpoint-written:2",
            "checkpoint-renamed:2",
            "iteration-logged:2",
            "iteration-logged:1",
        ];
        let first = critic_cli(&["--config", cfg, "--out", p], Some(faults[0]));
        assert!(killed(&first), "{}", String::from_utf8_lossy(&first.stderr));
        for fault in &faults[1..] {
            let out = critic_cli(&["--resume", p], Some(fault));
            assert!(
                killed(&out),
                "{fault}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let out = critic_cli(&["--resume", p], None);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_same_run(&whole, &parts);
        // Nothing is left of the interrupted checkpoint writes: the last two checkpoints and
        // `latest`.
        let left: Vec<_> = std::fs::read_dir(parts.join("checkpoints"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left.len(), 3, "{left:?}");
    }
}

#[test]
fn an_external_sigkill_at_a_random_moment_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let config = config("CartPole-v1", 10, 1);
    let cfg = write_config(dir.path(), &config);
    let cfg = cfg.to_str().unwrap();
    let whole = dir.path().join("whole");
    assert!(
        critic_cli(&["--config", cfg, "--out", whole.to_str().unwrap()], None)
            .status
            .success()
    );
    let parts = dir.path().join("parts");
    let p = parts.to_str().unwrap();
    for (k, wait_rows) in [3usize, 6].into_iter().enumerate() {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
        if k == 0 {
            cmd.args(["--config", cfg, "--out", p]);
        } else {
            cmd.args(["--resume", p]);
        }
        let mut child = cmd
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        loop {
            let n = std::fs::read_to_string(parts.join("progress.csv"))
                .map(|t| t.lines().count())
                .unwrap_or(0);
            if n > wait_rows || child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        child.kill().unwrap();
        child.wait().unwrap();
    }
    // What the SIGKILL left: `running` in status.json and a lock no process holds, which
    // `--resume` reports as a killed run (the out-of-memory killer leaves the same).
    assert!(!critic::run::is_locked(&parts));
    assert!(critic::run::was_killed(&parts));
    let out = critic_cli(&["--resume", p], None);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("ended without a chance to save"), "{err}");
    assert!(!critic::run::was_killed(&parts));
    assert_same_run(&whole, &parts);
}

/// The signal `critic sweep` has the kernel send its runs when the sweep dies.
const SWEEP_GONE: i32 = libc::SIGUSR1;

#[test]
fn sigterm_saves_a_checkpoint_and_exits_130() {
    stops_with_a_checkpoint_at(&[libc::SIGTERM], false);
}

/// `timeout` signals the run and then its process group, a service manager may signal it again:
/// SIGTERM is one stop request however often it comes, never a second Ctrl-C that quits at once.
#[test]
fn sigterm_twice_stops_a_run_once_with_a_checkpoint() {
    stops_with_a_checkpoint_at(&[libc::SIGTERM, libc::SIGTERM], false);
}

/// A run that `critic sweep` started takes its sweep's death (the kernel's parent-death
/// signal, which may come several times while the sweep's threads exit) as one request to
/// stop, never as a user's second Ctrl-C that quits without a checkpoint.
#[test]
fn the_sweeps_death_however_often_signalled_stops_a_run_once_with_a_checkpoint() {
    stops_with_a_checkpoint_at(&[SWEEP_GONE, SWEEP_GONE, SWEEP_GONE], true);
    // A batch system may send SIGTERM to the run itself as well as through its batch script.
    stops_with_a_checkpoint_at(&[libc::SIGTERM, SWEEP_GONE, libc::SIGTERM], true);
}

/// Starts a run (as a sweep's run with `as_sweep_run`), sends it `signals` once it has logged
/// three rows, and checks that it stops with exit status 130 and a checkpoint at its last row.
///
/// The signals come 20 ms apart, so that the kernel does not merge equal ones, and the run's
/// iterations (500 value steps) are long enough for the later ones to come while it is still
/// finishing the iteration the first one stopped.
fn stops_with_a_checkpoint_at(signals: &[i32], as_sweep_run: bool) {
    let dir = tempfile::tempdir().unwrap();
    let mut config = config("CartPole-v1", 200, 50);
    config.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 500 });
    let cfg = write_config(dir.path(), &config);
    let run = dir.path().join("run");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
    if as_sweep_run {
        cmd.env("CRITIC_SWEEP_PID", std::process::id().to_string());
    }
    let child = cmd
        .args([
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    loop {
        let n = std::fs::read_to_string(run.join("progress.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if n > 3 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    for &signal in signals {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, signal) };
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("--resume"), "{stdout}");
    let status = critic::run::read_status(&run).unwrap();
    assert_eq!(status.state, critic::run::RunState::Stopped);
    let latest = critic::run::checkpoint::latest(&run).unwrap().unwrap();
    assert_eq!(
        critic::run::checkpoint::iteration_of(&latest),
        Some(rows(&run).len() as u64 - 1),
        "the checkpoint is not at the last logged row"
    );
}

#[test]
fn resume_extends_a_finished_run_with_a_larger_total_steps() {
    let dir = tempfile::tempdir().unwrap();
    let short = config("CartPole-v1", 3, 10);
    let long = TrainConfig {
        total_steps: 5 * short.batch_size() as u64,
        ..short.clone()
    };
    let whole = dir.path().join("whole");
    critic::run(&long, &whole, &AtomicBool::new(false), |_, _| {}).unwrap();
    let run = dir.path().join("run");
    critic::run(&short, &run, &AtomicBool::new(false), |_, _| {}).unwrap();

    let err = critic::resume(&short, &run, &AtomicBool::new(false), |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("has finished") && err.contains("--total-steps"),
        "{err}"
    );

    let summary = critic::resume(&long, &run, &AtomicBool::new(false), |_, _| {}).unwrap();
    assert_eq!(summary.iterations, 5);
    // The finished run evaluated at its end (iteration 3); otherwise the rows and networks are
    // those of the run that was 5 iterations long from the start.
    let (a, b) = (rows(&whole), rows(&run));
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        if i != 3 {
            assert_eq!(x, y, "row {i}");
        }
    }
    let files = |r: &Path| {
        checkpoint_files(r)
            .into_iter()
            .filter(|(n, _)| n.ends_with(".bpk"))
            .collect::<Vec<_>>()
    };
    assert!(files(&whole) == files(&run), "networks differ");
    assert_eq!(TrainConfig::load(&run.join("config.toml")).unwrap(), long);
}

#[test]
fn resume_refuses_what_it_cannot_do_with_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let config = config("CartPole-v1", 2, 1);
    let run = dir.path().join("run");
    critic::run(&config, &run, &AtomicBool::new(false), |_, _| {}).unwrap();
    let r = run.to_str().unwrap();

    let not_a_run = critic_cli(&["--resume", dir.path().to_str().unwrap()], None);
    let err = String::from_utf8_lossy(&not_a_run.stderr);
    assert!(
        !not_a_run.status.success() && err.contains("not a run folder"),
        "{err}"
    );

    let finished = critic_cli(&["--resume", r], None);
    let err = String::from_utf8_lossy(&finished.stderr);
    assert!(
        !finished.status.success() && err.contains("has finished"),
        "{err}"
    );

    let other_env = critic_cli(
        &[
            "--resume",
            r,
            "--env",
            "Acrobot-v1",
            "--total-steps",
            "9999",
        ],
        None,
    );
    let err = String::from_utf8_lossy(&other_env.stderr);
    assert!(
        !other_env.status.success() && err.contains("`env` differs") && err.contains("Acrobot-v1"),
        "{err}"
    );

    let other_k = critic_cli(
        &["--resume", r, "--value-steps", "7", "--total-steps", "9999"],
        None,
    );
    let err = String::from_utf8_lossy(&other_k.stderr);
    assert!(err.contains("`algo.value_steps` differs"), "{err}");

    let smaller = TrainConfig {
        total_steps: 1,
        ..config.clone()
    };
    let err = critic::resume(&smaller, &run, &AtomicBool::new(false), |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("can only extend"), "{err}");

    // A folder in use by another process (here: this one holds its lock).
    let held = critic::run::RunFolder::open(&run).unwrap();
    let busy = critic_cli(&["--resume", r, "--total-steps", "9999"], None);
    let err = String::from_utf8_lossy(&busy.stderr);
    assert!(err.contains("in use by another critic process"), "{err}");
    drop(held);

    // A damaged checkpoint with no earlier one to go on from (the run keeps two: the earlier
    // one is removed here): the error names the file, and the run is left as it was.
    let latest = critic::run::checkpoint::latest(&run).unwrap().unwrap();
    for entry in std::fs::read_dir(run.join("checkpoints")).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() && path != latest {
            std::fs::remove_dir_all(path).unwrap();
        }
    }
    for file in ["actor_adam.bpk", "trainer.json", "envs.json", "critic.bpk"] {
        let path = latest.join(file);
        let good = std::fs::read(&path).unwrap();
        for bad in [&good[..good.len() / 2], &[][..]] {
            std::fs::write(&path, bad).unwrap();
            let out = critic_cli(&["--resume", r, "--total-steps", "9999"], None);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{file}: {err}");
            assert!(err.contains(file), "{file}: {err}");
        }
        std::fs::write(&path, good).unwrap();
    }

    // Nothing was changed by the refused attempts.
    assert_eq!(rows(&run).len(), 3);
    assert_eq!(TrainConfig::load(&run.join("config.toml")).unwrap(), config);
}

#[test]
fn two_processes_on_one_out_folder_never_mix() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    let cfgs: Vec<PathBuf> = [1u64, 2]
        .iter()
        .map(|&seed| {
            let c = TrainConfig {
                seed,
                ..config("CartPole-v1", 4, 1)
            };
            let d = dir.path().join(format!("c{seed}"));
            std::fs::create_dir(&d).unwrap();
            write_config(&d, &c)
        })
        .collect();
    let children: Vec<_> = cfgs
        .iter()
        .map(|c| {
            Command::new(env!("CARGO_BIN_EXE_critic"))
                .args(["--config", c.to_str().unwrap(), "--out", r])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let outs: Vec<Output> = children
        .into_iter()
        .map(|c| c.wait_with_output().unwrap())
        .collect();
    let winners: Vec<usize> = (0..2).filter(|&i| outs[i].status.success()).collect();
    assert_eq!(winners.len(), 1, "both or neither trained");
    let loser = &outs[1 - winners[0]];
    let err = String::from_utf8_lossy(&loser.stderr);
    assert!(
        err.contains("in use by another critic process") || err.contains("already holds a run"),
        "{err}"
    );
    assert!(!err.contains("what was saved"), "{err}");
    let config = TrainConfig::load(&run.join("config.toml")).unwrap();
    assert_eq!(config.seed, winners[0] as u64 + 1);
    assert_eq!(rows(&run).len(), 5);
}

/// Starts a run whose second iteration evaluates for a very long time (100,000 Pendulum
/// episodes: 20M steps), and returns once its first iteration is logged and checkpointed and the
/// second is under way: the child and its run folder.
fn start_a_long_evaluation(dir: &Path) -> (std::process::Child, PathBuf) {
    let mut c = config("Pendulum-v1", 4, 1);
    c.eval_every = 2 * c.batch_size() as u64;
    c.eval_episodes = 100_000;
    let cfg = write_config(dir, &c);
    let run = dir.join("run");
    let child = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args([
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    while rows_logged(&run) < 1
        || critic::run::checkpoint::latest(&run)
            .ok()
            .flatten()
            .is_none()
    {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(500));
    (child, run)
}

/// A stop request during a very long iteration (here an evaluation of 100,000 episodes) is
/// honoured within the grace of a few seconds, keeping the latest complete checkpoint.
#[test]
fn a_stop_during_a_long_evaluation_is_honoured_within_the_grace() {
    let dir = tempfile::tempdir().unwrap();
    let (child, run) = start_a_long_evaluation(dir.path());
    let asked = std::time::Instant::now();
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(asked.elapsed() < std::time::Duration::from_secs(30));
    assert!(err.contains("did not end within"), "{err}");
    let status = critic::run::read_status(&run).unwrap();
    assert_eq!(status.state, critic::run::RunState::Stopped);
    assert_eq!(status.checkpoint_iteration, 1);
    let latest = critic::run::checkpoint::latest(&run).unwrap().unwrap();
    assert_eq!(critic::run::checkpoint::iteration_of(&latest), Some(1));
}

/// A second Ctrl-C leaves at once, without a checkpoint, and says so in `status.json`: the next
/// start resumes from the latest checkpoint and does not take the run for a killed one.
#[test]
fn a_second_ctrl_c_leaves_at_once_and_the_run_is_not_taken_for_killed() {
    let dir = tempfile::tempdir().unwrap();
    // The first Ctrl-C cannot end the long evaluation before the second comes.
    let (child, run) = start_a_long_evaluation(dir.path());
    for _ in 0..2 {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted twice"), "{err}");
    let status = critic::run::read_status(&run).unwrap();
    assert_eq!(status.state, critic::run::RunState::Stopped);
    assert_eq!(status.checkpoint_iteration, 1);
    assert!(
        status.notes.iter().any(|n| n.contains("interrupted twice")),
        "{:?}",
        status.notes
    );
    assert!(!critic::run::was_killed(&run));
}

fn rows_logged(run: &Path) -> usize {
    std::fs::read_to_string(run.join("progress.csv"))
        .map_or(0, |t| t.lines().count().saturating_sub(1))
}
