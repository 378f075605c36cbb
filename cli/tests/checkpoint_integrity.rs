//! A checkpoint changed on disk is an error that names the file, never data loaded silently,
//! and a run folder whose `checkpoints/latest` is lost resumes from its newest complete
//! checkpoint without deleting it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicBool, Ordering};

use critic::TrainConfig;
use critic::run::checkpoint::{
    ACTOR_ADAM_FILE, ACTOR_FILE, CRITIC_ADAM_FILE, CRITIC_FILE, TRAINER_FILE,
};

/// A CartPole run of `iterations` iterations that checkpoints every iteration.
fn config(iterations: u64) -> TrainConfig {
    let mut c = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
    c.algo = critic::Algo::Vpg(critic::Vpg { value_steps: 3 });
    c.num_envs = 4;
    c.num_steps = 64;
    c.total_steps = iterations * c.batch_size() as u64;
    c.checkpoint_every = c.batch_size() as u64;
    c.eval_every = 0;
    c
}

fn critic_cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .env_remove(critic::fault::FAULT_ENV_VAR)
        .output()
        .unwrap()
}

/// A run folder trained to iteration `stop_at` of a run of `iterations`, stopped there.
fn stopped_run(dir: &Path, name: &str, iterations: u64, stop_at: u64) -> PathBuf {
    let run = dir.join(name);
    let stop = AtomicBool::new(false);
    critic::run(&config(iterations), &run, &stop, |_, s| {
        if s.iteration == stop_at {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    run
}

fn latest(run: &Path) -> PathBuf {
    critic::run::checkpoint::latest(run).unwrap().unwrap()
}

/// Writes 16 bytes of garbage into the middle of `path`.
fn corrupt(path: &Path) {
    let mut bytes = std::fs::read(path).unwrap();
    let mid = bytes.len() / 2;
    for (i, b) in bytes[mid..mid + 16].iter_mut().enumerate() {
        *b = !*b ^ (i as u8);
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn a_corrupt_weight_or_optimizer_file_is_refused_by_resume_and_evaluate_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    for file in [ACTOR_FILE, CRITIC_FILE, ACTOR_ADAM_FILE, CRITIC_ADAM_FILE] {
        let run = stopped_run(dir.path(), file, 4, 2);
        let path = latest(&run).join(file);
        let before = std::fs::read(&path).unwrap();
        corrupt(&path);
        let r = run.to_str().unwrap();
        for args in [
            vec!["--resume", r],
            vec!["--evaluate", r, "--episodes", "1"],
        ] {
            let out = critic_cli(&args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(
                !out.status.success(),
                "{args:?} accepted a corrupt {file}: {err}"
            );
            assert!(
                err.contains(file) && err.contains("corrupt"),
                "{args:?}: {err}"
            );
        }
        // Nothing was changed: the checkpoint is where it was, with the corrupt file as found.
        assert_eq!(latest(&run), run.join("checkpoints/00000002"));
        assert_ne!(std::fs::read(&path).unwrap(), before);
    }
}

#[test]
fn counters_that_disagree_with_the_checkpoint_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let run = stopped_run(dir.path(), "run", 4, 2);
    let ckpt = latest(&run);
    let trainer = ckpt.join(TRAINER_FILE);
    let text = std::fs::read_to_string(&trainer).unwrap();
    let edited = text.replacen("\"iteration\": 2", "\"iteration\": 3", 1);
    assert_ne!(edited, text);
    std::fs::write(&trainer, edited).unwrap();
    // The checksum catches the edit.
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains(TRAINER_FILE) && err.contains("corrupt"),
        "{err}"
    );
    // Without checksums (a checkpoint of an older critic), the counters must still agree with
    // the folder's name and with each other.
    std::fs::remove_file(ckpt.join(critic::run::checksums::CHECKSUMS_FILE)).unwrap();
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("does not agree") && err.contains("iteration 2"),
        "{err}"
    );
}

#[test]
fn a_lost_latest_pointer_resumes_from_the_newest_complete_checkpoint_and_keeps_it() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    critic::run(&config(5), &whole, &AtomicBool::new(false), |_, _| {}).unwrap();
    let run = stopped_run(dir.path(), "parts", 5, 3);
    let ckpt = latest(&run);
    std::fs::remove_file(run.join("checkpoints/latest")).unwrap();
    // Evaluation finds it too.
    let eval = critic_cli(&["--evaluate", run.to_str().unwrap(), "--episodes", "1"]);
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("was missing") && err.contains("00000003"),
        "{err}"
    );
    assert!(
        !ckpt.exists() || latest(&run) == ckpt,
        "superseded only by a newer one"
    );
    assert_eq!(latest(&run), run.join("checkpoints/00000005"));
    assert_eq!(
        critic::run::progress::comparable_rows(&run.join("progress.csv")).unwrap(),
        critic::run::progress::comparable_rows(&whole.join("progress.csv")).unwrap()
    );
    for file in [
        ACTOR_FILE,
        CRITIC_FILE,
        ACTOR_ADAM_FILE,
        CRITIC_ADAM_FILE,
        TRAINER_FILE,
    ] {
        assert_eq!(
            std::fs::read(latest(&run).join(file)).unwrap(),
            std::fs::read(latest(&whole).join(file)).unwrap(),
            "{file}"
        );
    }
}

#[test]
fn a_lost_pointer_with_only_corrupt_checkpoints_is_refused_and_nothing_is_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let run = stopped_run(dir.path(), "run", 4, 2);
    let ckpt = latest(&run);
    std::fs::remove_file(run.join("checkpoints/latest")).unwrap();
    corrupt(&ckpt.join(ACTOR_FILE));
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("is missing"), "{err}");
    assert!(ckpt.is_dir(), "the checkpoint folder was deleted");
}
