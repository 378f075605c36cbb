//! Small mistakes a user makes, each answered with a clear message and nothing changed on
//! disk (the "nothing lost" review's list of smaller faults).

use std::path::Path;
use std::process::{Command, Output};

fn critic_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_critic"))
        .current_dir(dir)
        .args(args)
        .env_remove(critic::fault::FAULT_ENV_VAR)
        .output()
        .unwrap()
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// A tiny CartPole run folder `name` in `dir` (4 envs x 64 steps, `iterations` iterations,
/// a checkpoint after each), trained with the CLI from `dir` with a relative `--out`.
fn tiny_run(dir: &Path, name: &str, total_steps: u64) -> Output {
    let cfg = dir.join(format!("{name}.toml"));
    let mut c = critic::TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    c.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 2 });
    (c.num_envs, c.num_steps, c.total_steps) = (4, 64, total_steps);
    c.checkpoint_every = 256;
    c.eval_every = 0;
    std::fs::write(&cfg, c.to_toml()).unwrap();
    critic_in(dir, &["--config", cfg.to_str().unwrap(), "--out", name])
}

#[test]
fn a_relative_out_folder_gives_a_tensorboard_command_with_a_path() {
    let dir = tempfile::tempdir().unwrap();
    let out = tiny_run(dir.path(), "rel", 512);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("tensorboard --logdir .)"), "{stdout}");
}

#[test]
fn the_finished_refusal_names_the_steps_the_run_trained() {
    let dir = tempfile::tempdir().unwrap();
    // 1000 steps in batches of 256: four iterations, 1024 steps.
    assert!(tiny_run(dir.path(), "run", 1000).status.success());
    let out = critic_in(dir.path(), &["--resume", "run"]);
    let (_, err) = text(&out);
    assert!(
        !out.status.success() && err.contains("larger than 1024"),
        "{err}"
    );
    let out = critic_in(dir.path(), &["--resume", "run", "--total-steps", "1024"]);
    assert!(!out.status.success());
    let out = critic_in(dir.path(), &["--resume", "run", "--total-steps", "1025"]);
    assert!(out.status.success(), "{}", text(&out).1);
}

#[test]
fn a_resume_on_flex_prints_nothing_from_a_backend_it_does_not_use() {
    // Burn loads a checkpoint's Adam state on its default device, the first GPU backend
    // compiled in; without a display, wgpu's probe printed "error: XDG_RUNTIME_DIR is invalid".
    let dir = tempfile::tempdir().unwrap();
    assert!(tiny_run(dir.path(), "run", 512).status.success());
    let out = Command::new(env!("CARGO_BIN_EXE_critic"))
        .current_dir(dir.path())
        .args(["--resume", "run", "--total-steps", "1024"])
        .env_remove(critic::fault::FAULT_ENV_VAR)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("BURN_DEVICE")
        .output()
        .unwrap();
    let (_, err) = text(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        !err.contains("XDG_RUNTIME_DIR") && !err.lines().any(|l| l.starts_with("error")),
        "{err}"
    );
}

#[test]
fn resuming_a_checkpoint_folder_names_its_run_folder_and_touches_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let stop_early = tiny_run(dir.path(), "run", 512);
    assert!(stop_early.status.success());
    let ckpt = dir.path().join("run/checkpoints/00000002");
    assert!(ckpt.is_dir());
    let before: Vec<_> = std::fs::read_dir(&ckpt)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let out = critic_in(dir.path(), &["--resume", ckpt.to_str().unwrap()]);
    let (_, err) = text(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("is a checkpoint folder of the run folder") && err.contains("run"),
        "{err}"
    );
    assert!(!err.contains("older critic"), "{err}");
    let after: Vec<_> = std::fs::read_dir(&ckpt)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(before, after, "the checkpoint folder was changed");
}

#[test]
fn an_emptied_checkpoint_config_is_named_not_read_as_defaults() {
    let dir = tempfile::tempdir().unwrap();
    assert!(tiny_run(dir.path(), "run", 512).status.success());
    let ckpt = dir.path().join("run/checkpoints/00000002");
    std::fs::write(ckpt.join("config.toml"), "").unwrap();
    let out = critic_in(dir.path(), &["--evaluate", "run", "--episodes", "1"]);
    let (_, err) = text(&out);
    assert!(
        !out.status.success() && err.contains("config.toml"),
        "{err}"
    );
    // With checksums that match the emptied file (a checkpoint made by hand), the missing keys
    // say it.
    std::fs::remove_file(ckpt.join(critic::run::checksums::CHECKSUMS_FILE)).unwrap();
    critic::run::checksums::seal(&ckpt).unwrap();
    let out = critic_in(dir.path(), &["--evaluate", "run", "--episodes", "1"]);
    let (_, err) = text(&out);
    assert!(
        !out.status.success() && err.contains("has no `env`"),
        "{err}"
    );
}

#[test]
fn a_record_path_is_checked_before_anything_is_evaluated() {
    let dir = tempfile::tempdir().unwrap();
    assert!(tiny_run(dir.path(), "run", 512).status.success());
    let out = critic_in(dir.path(), &["--evaluate", "run", "--record", "hop.mp4"]);
    let (stdout, err) = text(&out);
    assert!(!out.status.success() && err.contains("only .gif"), "{err}");
    assert!(
        !stdout.contains("mean return"),
        "it evaluated first: {stdout}"
    );
    std::fs::write(dir.path().join("notes.gif"), "my notes").unwrap();
    let out = critic_in(dir.path(), &["--evaluate", "run", "--record", "notes.gif"]);
    let (stdout, err) = text(&out);
    assert!(!out.status.success() && err.contains("not a GIF"), "{err}");
    assert!(!stdout.contains("mean return"), "{stdout}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("notes.gif")).unwrap(),
        "my notes"
    );
}

#[test]
fn a_temporary_file_left_by_a_kill_is_removed_on_resume() {
    let dir = tempfile::tempdir().unwrap();
    assert!(tiny_run(dir.path(), "run", 512).status.success());
    let leftover = dir.path().join("run/.learning_curve.svg.tmp-99999");
    std::fs::write(&leftover, "half a figure").unwrap();
    let out = critic_in(dir.path(), &["--resume", "run", "--total-steps", "1024"]);
    assert!(out.status.success(), "{}", text(&out).1);
    assert!(!leftover.exists());
}

#[test]
fn a_dry_run_on_another_grids_folder_is_refused_as_the_sweep_is() {
    let dir = tempfile::tempdir().unwrap();
    let grid = |seeds: &str| {
        vec![
            "sweep",
            "--envs",
            "CartPole-v1",
            "--algos",
            "vpg:1",
            "--seeds",
            seeds.into(),
            "--total-steps",
            "512",
            "--set",
            "num_steps=32",
            "--no-plot",
            "--out",
            "sw",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>()
    };
    let args = grid("1");
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    assert!(critic_in(dir.path(), &refs).status.success());
    let mut other = grid("2");
    other.push("--dry-run".into());
    let refs: Vec<&str> = other.iter().map(String::as_str).collect();
    let out = critic_in(dir.path(), &refs);
    let (stdout, err) = text(&out);
    assert!(!out.status.success(), "{stdout}{err}");
    assert!(
        err.contains("holds another sweep") && err.contains("--total-steps 512"),
        "{err}"
    );
    assert!(!err.contains("Some("), "{err}");
}
