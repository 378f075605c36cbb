//! Bad input and faults, tried as a new user would: each gets a clear error, and nothing a
//! user saved is lost or left half-written.

#[path = "../../tests/support/skip.rs"]
mod skip;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::AtomicBool;

use critic::TrainConfig;

fn critic_cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .env_remove(critic::fault::FAULT_ENV_VAR)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into()
}

fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Every file under `dir`, recursively.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(files(&path));
        } else {
            out.push(path);
        }
    }
    out
}

#[test]
fn divergence_stops_the_run_on_discrete_and_continuous_envs_and_writes_nothing_non_finite() {
    let dir = tempfile::tempdir().unwrap();
    for env in ["CartPole-v1", "Pendulum-v1"] {
        let cfg = write_config(
            dir.path(),
            &format!("{env}.toml"),
            &format!("env = \"{env}\"\nvalue_lr = 1e30\ntotal_steps = 20000\n"),
        );
        let run = dir.path().join(env);
        let out = critic_cli(&[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(
            err.contains("iteration 1")
                && err.contains("the critic's loss is inf")
                && err.contains("value step")
                && err.contains("Lower the learning rates")
                && err.contains("has no checkpoint yet"),
            "{env}: {err}"
        );
        assert!(
            files(&run)
                .iter()
                .all(|f| f.extension().is_none_or(|e| e != "bpk")),
            "{env}: networks were written"
        );
        let csv = std::fs::read_to_string(run.join("progress.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1, "{csv}");
        let status = critic::run::read_status(&run).unwrap();
        assert_eq!(status.state, critic::run::RunState::Failed);
    }
}

#[test]
fn a_batch_of_one_logs_no_nan() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(
        dir.path(),
        "c.toml",
        "env = \"CartPole-v1\"\nnum_envs = 1\nnum_steps = 1\ntotal_steps = 3\n",
    );
    let run = dir.path().join("run");
    let out = critic_cli(&[
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let csv = std::fs::read_to_string(run.join("progress.csv")).unwrap();
    assert!(!csv.contains("NaN") && !csv.contains("inf"), "{csv}");
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let ev = header
        .iter()
        .position(|c| *c == "explained_variance")
        .unwrap();
    for row in csv.lines().skip(1) {
        assert_eq!(row.split(',').nth(ev), Some(""), "{row}");
    }
}

#[test]
fn configs_that_cannot_run_are_refused_before_any_folder_is_made() {
    let dir = tempfile::tempdir().unwrap();
    for (text, want) in [
        ("num_envs = 100000\n", "num_envs must be at most 1024"),
        ("cpu_threads = 100000\n", "cpu_threads must be at most 256"),
        ("obs_clip = inf\n", "obs_clip must be a finite"),
        (
            "[actor]\nlog_std_init = 100.0\n",
            "log_std_init must lie in",
        ),
        // Sizes that would run out of memory or never finish an iteration.
        (
            "[algo]\nname = \"ppo\"\nepochs = 1000000000\n",
            "algo.epochs must be between 1 and 1000",
        ),
        (
            "[algo]\nname = \"vpg\"\nvalue_steps = 1000000000\n",
            "algo.value_steps must be between 1 and 10000",
        ),
        (
            "[actor]\nhidden = [100000, 100000]\n",
            "would have more than 100000000 parameters",
        ),
        (
            "[critic]\nhidden = [9223372036854775807]\n",
            "would have more than 100000000 parameters",
        ),
        (
            "eval_episodes = 1000000000\n",
            "eval_episodes must be at most 100000",
        ),
        (
            "eval_max_episode_steps = 1000000000000\n",
            "eval_max_episode_steps must be at most",
        ),
    ] {
        let cfg = write_config(
            dir.path(),
            "c.toml",
            &format!("env = \"CartPole-v1\"\n{text}"),
        );
        let run = dir.path().join("run");
        let out = critic_cli(&[
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(err.contains(want), "{err}");
        assert!(!run.exists(), "{text}: a folder was made");
    }
    // A partial [actor] table takes the defaults for the rest.
    let cfg = write_config(
        dir.path(),
        "c.toml",
        "env = \"CartPole-v1\"\n[actor]\nhidden = [8]\n",
    );
    let out = critic_cli(&["--config", cfg.to_str().unwrap(), "--print-config"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("log_std_init = -0.5"));
}

#[test]
fn native_envs_need_no_python_and_a_misspelt_name_lists_the_known_envs() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let out = critic_cli(&[
        "--env",
        "CartPole-v1",
        "--total-steps",
        "2048",
        "--python-venv",
        "/nonexistent/venv",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = critic_cli(&[
        "--env",
        "CartPoel-v1",
        "--python-venv",
        "/nonexistent/venv",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    let err = stderr(&out);
    assert!(
        !out.status.success()
            && err.contains("unknown env `CartPoel-v1`")
            && err.contains("CartPole-v1, Pendulum-v1"),
        "{err}"
    );
}

#[test]
fn evaluate_checks_the_env_against_the_policy() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    let out = critic_cli(&["--env", "CartPole-v1", "--total-steps", "2048", "--out", r]);
    assert!(out.status.success(), "{}", stderr(&out));

    let out = critic_cli(&["--evaluate", r, "--env", "Pendulum-v1", "--episodes", "1"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("env `Pendulum-v1` has observation space") && err.contains("trained on"),
        "{err}"
    );
    let out = critic_cli(&["--evaluate", r, "--env", "CartPole-v1", "--episodes", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));

    // A config.toml edited to name an env with other spaces: an error, not a panic.
    let checkpoint = critic::run::checkpoint::latest(&run).unwrap().unwrap();
    let path = checkpoint.join("config.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("CartPole-v1", "Acrobot-v1")).unwrap();
    // The checksums catch the edit ...
    let out = critic_cli(&["--evaluate", r, "--episodes", "1"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("config.toml is corrupt"), "{err}");
    // ... and with checksums that match the edit, and the run's config.toml edited the same
    // way (a run made by hand), the spaces do.
    std::fs::remove_file(checkpoint.join(critic::run::checksums::CHECKSUMS_FILE)).unwrap();
    critic::run::checksums::seal(&checkpoint).unwrap();
    let run_config = run.join("config.toml");
    let text = std::fs::read_to_string(&run_config).unwrap();
    std::fs::write(&run_config, text.replace("CartPole-v1", "Acrobot-v1")).unwrap();
    let out = critic_cli(&["--evaluate", r, "--episodes", "1"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("env `Acrobot-v1` has observation space"),
        "{err}"
    );
}

#[test]
fn evaluate_refuses_an_unbounded_episode_count() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    let out = critic_cli(&["--env", "CartPole-v1", "--total-steps", "2048", "--out", r]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = critic_cli(&["--evaluate", r, "--episodes", "1000000000"]);
    let err = stderr(&out);
    assert!(
        !out.status.success() && err.contains("--episodes") && err.contains("100000"),
        "{err}"
    );
}

#[test]
fn evaluation_episodes_are_capped() {
    let mut config = TrainConfig::preset("vpg", "Pendulum-v1").unwrap();
    config.total_steps = config.batch_size() as u64;
    config.eval_episodes = 1;
    for (cap, want) in [(0, 10_000.0), (37, 37.0)] {
        config.eval_max_episode_steps = cap;
        // The raw env has no time limit: its episodes never end on their own.
        let eval = Box::new(critic::envs::classic::Pendulum::new());
        let mut trainer = critic::Trainer::builder(config.clone())
            .eval_env(eval)
            .build()
            .unwrap();
        let stats = trainer.iteration().unwrap();
        assert_eq!(stats.eval.unwrap().mean_length, want);
    }
}

/// Mounts a tmpfs of `size` at `dir` (with `ro` for a read-only one), or says why not.
fn mount_tmpfs(dir: &Path, options: &str) -> Result<(), String> {
    std::fs::create_dir_all(dir).unwrap();
    let out = Command::new("mount")
        .args(["-t", "tmpfs", "-o", options, "tmpfs"])
        .arg(dir)
        .output()
        .map_err(|e| format!("cannot run mount: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).trim().to_string())
    }
}

fn umount(dir: &Path) {
    let _ = Command::new("umount").arg(dir).status();
}

#[test]
fn a_full_disk_or_a_read_only_folder_fails_cleanly_and_a_copy_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let small = dir.path().join("small");
    if let Err(why) = mount_tmpfs(&small, "size=300k") {
        skip::skipped(
            "tmpfs",
            "a_full_disk_or_a_read_only_folder_fails_cleanly",
            &format!("no tmpfs mount ({why})"),
        );
        return;
    }
    let mut config = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    config.total_steps = 30 * config.batch_size() as u64;
    config.checkpoint_every = config.batch_size() as u64;
    config.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 3 });
    let run = small.join("run");
    let result = critic::run(&config, &run, &AtomicBool::new(false), |_, _| {});
    let err = result.expect_err("30 checkpoints fit in 300k").to_string();
    // Copy what is there before the tmpfs goes.
    let copy = dir.path().join("copy");
    let cp = Command::new("cp")
        .arg("-a")
        .arg(&run)
        .arg(&copy)
        .status()
        .unwrap();
    umount(&small);
    assert!(cp.success());
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("latest complete checkpoint"), "{err}");
    let leftovers: Vec<_> = std::fs::read_dir(copy.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let device = critic::device::DeviceSpec::Flex.device().unwrap();
    critic::TrainedPolicy::load(&copy, &device).expect("the last good checkpoint loads");

    // On a disk with room, the copy resumes into the same run as an uninterrupted one.
    let summary = critic::resume(&config, &copy, &AtomicBool::new(false), |_, _| {}).unwrap();
    assert_eq!(summary.iterations, 30);
    let whole = dir.path().join("whole");
    critic::run(&config, &whole, &AtomicBool::new(false), |_, _| {}).unwrap();
    let strip = |p: &Path| critic::run::progress::comparable_rows(&p.join("progress.csv")).unwrap();
    assert_eq!(strip(&copy), strip(&whole));

    let ro = dir.path().join("ro");
    if let Err(why) = mount_tmpfs(&ro, "ro,size=64k") {
        skip::skipped(
            "tmpfs",
            "a_full_disk_or_a_read_only_folder_fails_cleanly (its read-only part)",
            &why,
        );
        return;
    }
    let out = critic_cli(&[
        "--env",
        "CartPole-v1",
        "--out",
        ro.join("run").to_str().unwrap(),
    ]);
    umount(&ro);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("Read-only file system") && err.contains("run"),
        "{err}"
    );
}

#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_full_disk_at_the_very_end_leaves_a_run_that_resume_finishes() {
    let dir = tempfile::tempdir().unwrap();
    // Four iterations of 2048 steps and one checkpoint, the final one: the first pass of each
    // write point below is the run's last.
    let cfg = write_config(
        dir.path(),
        "short.toml",
        "env = \"CartPole-v1\"\ntotal_steps = 8192\ncheckpoint_every = 8192\n\
         [algo]\nname = \"vpg\"\nvalue_steps = 3\n",
    );
    let cfg = cfg.to_str().unwrap();
    let whole = dir.path().join("whole");
    let out = critic_cli(&["--config", cfg, "--out", whole.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let rows = |r: &Path| critic::run::progress::comparable_rows(&r.join("progress.csv")).unwrap();
    let checkpoint_files = |r: &Path| {
        let latest = critic::run::checkpoint::latest(r).unwrap().unwrap();
        let mut f: Vec<(String, Vec<u8>)> = std::fs::read_dir(&latest)
            .unwrap()
            .map(|e| e.unwrap())
            .map(|e| {
                (
                    e.file_name().to_string_lossy().into(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        f.sort();
        f
    };
    for point in ["curve-write", "latest-write"] {
        let run = dir.path().join(point);
        let r = run.to_str().unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_critic"))
            .args(["--config", cfg, "--out", r])
            .env(critic::fault::FAULT_ENV_VAR, format!("{point}:1:ENOSPC"))
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{point}: {err}");
        assert!(
            err.contains("No space left on device")
                && err.contains("final checkpoint")
                && err.contains("finishes the run"),
            "{point}: {err}"
        );
        assert_ne!(
            critic::run::read_status(&run).map(|s| s.state),
            Some(critic::run::RunState::Finished),
            "{point}"
        );
        // Once there is room, --resume finishes it: the same run as an uninterrupted one.
        let out = critic_cli(&["--resume", r]);
        assert!(out.status.success(), "{point}: {}", stderr(&out));
        assert_eq!(
            critic::run::read_status(&run).unwrap().state,
            critic::run::RunState::Finished,
            "{point}"
        );
        assert!(run.join("learning_curve.svg").is_file(), "{point}");
        assert_eq!(rows(&run), rows(&whole), "{point}");
        assert!(
            checkpoint_files(&run) == checkpoint_files(&whole),
            "{point}"
        );
        let out = critic_cli(&["--resume", r]);
        assert!(
            !out.status.success() && stderr(&out).contains("has finished"),
            "{point}: {}",
            stderr(&out)
        );
    }
}

#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_run_failing_on_a_disk_that_stays_full_records_that_it_failed() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(
        dir.path(),
        "short.toml",
        "env = \"CartPole-v1\"\ntotal_steps = 4096\ncheckpoint_every = 4096\n\
         [algo]\nname = \"vpg\"\nvalue_steps = 3\n",
    );
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    // The disk fills while the final curve is written and stays full: no new status.json fits.
    let out = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(["--config", cfg.to_str().unwrap(), "--out", r])
        .env(critic::fault::FAULT_ENV_VAR, "curve-write:1:FULL")
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    let status = critic::run::read_status(&run).expect("status.json reads");
    assert_eq!(status.state, critic::run::RunState::Failed, "{err}");
    assert!(!critic::run::was_killed(&run));
    // Once there is room, --resume finishes it, and calls it neither killed nor lost.
    let out = critic_cli(&["--resume", r]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("without a chance to save"), "{err}");
    assert_eq!(
        critic::run::read_status(&run).unwrap().state,
        critic::run::RunState::Finished
    );
}

#[cfg(feature = "gymnasium")]
mod gymnasium {
    use super::*;

    fn fixtures() -> String {
        format!("{}/tests/fixtures", env!("CARGO_MANIFEST_DIR"))
    }

    fn faulty_run(dir: &Path, env: &str, extra: &[&str], fault: Option<&str>) -> (PathBuf, Output) {
        let cfg = write_config(
            dir,
            "c.toml",
            &format!(
                "env = \"faulty_envs:{env}\"\nnum_envs = 2\nnum_steps = 64\ntotal_steps = 2560\n\
                 checkpoint_every = 384\neval_every = 0\n[algo]\nname = \"vpg\"\nvalue_steps = 2\n"
            ),
        );
        let run = dir.join(env);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
        if extra.is_empty() {
            cmd.args([
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                run.to_str().unwrap(),
            ]);
        } else {
            cmd.args(extra);
        }
        cmd.env("PYTHONPATH", fixtures()).env("RUST_BACKTRACE", "0");
        cmd.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
        match fault {
            Some(f) => cmd.env(critic::fault::FAULT_ENV_VAR, f),
            None => cmd.env_remove(critic::fault::FAULT_ENV_VAR),
        };
        (run, cmd.output().unwrap())
    }

    #[test]
    fn an_env_that_raises_or_diverges_mid_run_keeps_the_last_good_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        // Each env raises (or returns 1e30) at its 601st step: in iteration 10; checkpoints
        // are written every 3 iterations.
        for (env, want) in [
            (
                "FaultyRaise-v0",
                "RuntimeError: the simulator crashed (a test fault)",
            ),
            ("FaultyHuge-v0", "the critic's loss is inf"),
        ] {
            let (run, out) = faulty_run(dir.path(), env, &[], None);
            let err = stderr(&out);
            assert_eq!(out.status.code(), Some(1), "{err}");
            assert!(err.contains(want), "{env}: {err}");
            assert!(
                err.contains("latest complete checkpoint") && err.contains("iteration 9"),
                "{env}: {err}"
            );
            if env == "FaultyHuge-v0" {
                assert!(
                    err.contains("iteration 10: ")
                        && err.contains("Last finite losses (iteration 9)"),
                    "{err}"
                );
            }
            let latest = critic::run::checkpoint::latest(&run).unwrap().unwrap();
            assert_eq!(critic::run::checkpoint::iteration_of(&latest), Some(9));
            let policy = critic::TrainedPolicy::load(
                &run,
                &critic::device::DeviceSpec::Flex.device().unwrap(),
            )
            .unwrap();
            assert!(policy.value(&[0.1, 0.2, 0.3]).unwrap().is_finite());
            assert_eq!(
                critic::run::read_status(&run).unwrap().state,
                critic::run::RunState::Failed
            );
        }
    }

    #[test]
    #[cfg_attr(
        not(feature = "fault-injection"),
        ignore = "needs --features fault-injection"
    )]
    fn an_env_without_saved_state_starts_fresh_episodes_on_resume_and_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let (run, out) = faulty_run(
            dir.path(),
            "FaultyNever-v0",
            &[],
            Some("iteration-logged:4"),
        );
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(out.status.signal(), Some(9), "{}", stderr(&out));
        let r = run.to_str().unwrap();
        let (_, out) = faulty_run(dir.path(), "FaultyNever-v0", &["--resume", r], None);
        let err = stderr(&out);
        assert!(out.status.success(), "{err}");
        assert!(
            err.contains("cannot save their state") && err.contains("fresh episodes"),
            "{err}"
        );
        let status = critic::run::read_status(&run).unwrap();
        assert!(
            status.notes.iter().any(|n| n.contains("fresh episodes")),
            "{status:?}"
        );
    }
}
