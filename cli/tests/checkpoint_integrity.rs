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
fn a_corrupt_latest_checkpoint_is_named_by_evaluate_and_resume_goes_on_from_the_previous_one() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    critic::run(&config(4), &whole, &AtomicBool::new(false), |_, _| {}).unwrap();
    let rows = |r: &Path| critic::run::progress::comparable_rows(&r.join("progress.csv")).unwrap();
    for file in [ACTOR_FILE, CRITIC_FILE, ACTOR_ADAM_FILE, CRITIC_ADAM_FILE] {
        let run = stopped_run(dir.path(), file, 4, 2);
        let path = latest(&run).join(file);
        corrupt(&path);
        let r = run.to_str().unwrap();
        let out = critic_cli(&["--evaluate", r, "--episodes", "1"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(file) && err.contains("corrupt"),
            "--evaluate took a corrupt {file}: {err}"
        );
        assert_eq!(latest(&run), run.join("checkpoints/00000002"));
        // The run keeps its previous checkpoint, which evaluates ...
        let previous = run.join("checkpoints/00000001");
        let out = critic_cli(&["--evaluate", previous.to_str().unwrap(), "--episodes", "1"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // ... and --resume goes on from it, to the same end.
        let out = critic_cli(&["--resume", r]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{file}: {err}");
        assert!(
            err.contains(file) && err.contains("resuming from the previous one"),
            "{file}: {err}"
        );
        assert_eq!(rows(&run), rows(&whole), "{file}");
        let status = critic::run::read_status(&run).unwrap();
        assert!(
            status.notes.iter().any(|n| n.contains("previous one")),
            "{status:?}"
        );
    }
    // With no earlier checkpoint, --resume refuses, naming the file, and changes nothing.
    let run = stopped_run(dir.path(), "first", 4, 1);
    let path = latest(&run).join(ACTOR_FILE);
    corrupt(&path);
    let before = std::fs::read(&path).unwrap();
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains(ACTOR_FILE) && err.contains("corrupt"),
        "{err}"
    );
    assert_eq!(latest(&run), run.join("checkpoints/00000001"));
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

#[test]
fn counters_that_disagree_with_the_checkpoint_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // Stopped at its first checkpoint, so that there is no earlier one to go on from.
    let run = stopped_run(dir.path(), "run", 4, 1);
    let ckpt = latest(&run);
    let trainer = ckpt.join(TRAINER_FILE);
    let text = std::fs::read_to_string(&trainer).unwrap();
    let edited = text.replacen("\"iteration\": 1", "\"iteration\": 3", 1);
    assert_ne!(edited, text);
    std::fs::write(&trainer, edited).unwrap();
    // The checksum catches the edit.
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains(TRAINER_FILE) && err.contains("corrupt"),
        "{err}"
    );
    // With checksums that match the edit (a checkpoint made by hand), the counters must still
    // agree with the folder's name and with each other.
    std::fs::remove_file(ckpt.join(critic::run::checksums::CHECKSUMS_FILE)).unwrap();
    critic::run::checksums::seal(&ckpt).unwrap();
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("does not agree") && err.contains("iteration 1"),
        "{err}"
    );
}

#[test]
fn a_lost_latest_pointer_resumes_from_the_newest_complete_checkpoint_and_keeps_it() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    critic::run(&config(5), &whole, &AtomicBool::new(false), |_, _| {}).unwrap();
    // Deleted, or emptied (as a crash can leave a file being replaced on some file systems).
    for how in ["missing", "empty"] {
        resumes_without_its_pointer(&whole, &dir.path().join(how), how);
    }
}

/// Asserts that a stopped run whose `checkpoints/latest` is `how` ("missing" or "empty")
/// evaluates and resumes from its newest complete checkpoint into the run `whole`.
fn resumes_without_its_pointer(whole: &Path, parent: &Path, how: &str) {
    std::fs::create_dir_all(parent).unwrap();
    let run = stopped_run(parent, "parts", 5, 3);
    let ckpt = latest(&run);
    let pointer = run.join("checkpoints/latest");
    match how {
        "missing" => std::fs::remove_file(&pointer).unwrap(),
        _ => std::fs::write(&pointer, "").unwrap(),
    }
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
        err.contains(&format!("was {how}")) && err.contains("00000003"),
        "{how}: {err}"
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
            std::fs::read(latest(whole).join(file)).unwrap(),
            "{file}"
        );
    }
}

#[test]
fn a_lost_pointer_with_only_corrupt_checkpoints_is_refused_and_nothing_is_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let run = stopped_run(dir.path(), "run", 4, 2);
    std::fs::remove_file(run.join("checkpoints/latest")).unwrap();
    // Both checkpoints the run keeps.
    let kept = [1, 2].map(|i| run.join(format!("checkpoints/{i:08}")));
    for ckpt in &kept {
        corrupt(&ckpt.join(ACTOR_FILE));
    }
    let out = critic_cli(&["--resume", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("is missing"), "{err}");
    for ckpt in &kept {
        assert!(ckpt.is_dir(), "the checkpoint folder {ckpt:?} was deleted");
    }
}

#[test]
fn a_checkpoint_copied_in_from_another_run_is_never_taken_for_the_runs_own() {
    let dir = tempfile::tempdir().unwrap();
    let other = dir.path().join("other");
    let mut seed2 = config(4);
    seed2.seed = 2;
    critic::run(&seed2, &other, &AtomicBool::new(false), |_, _| {}).unwrap();
    let run = stopped_run(dir.path(), "run", 4, 2);
    let r = run.to_str().unwrap();
    // The other run's final checkpoint, copied in and named latest: refused by resume (not
    // "has finished") and by evaluate.
    let foreign = run.join("checkpoints/00000004");
    let copied = Command::new("cp")
        .arg("-a")
        .arg(latest(&other))
        .arg(&foreign)
        .status()
        .unwrap();
    assert!(copied.success());
    std::fs::write(run.join("checkpoints/latest"), "00000004\n").unwrap();
    for args in [
        vec!["--resume", r],
        vec!["--evaluate", r, "--episodes", "1"],
    ] {
        let out = critic_cli(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains("is not this run's") && err.contains("`seed`"),
            "{args:?}: {err}"
        );
    }
    // With latest lost, the run's own newest checkpoint is found, not the foreign one, and the
    // run goes on to the same end as an uninterrupted one.
    std::fs::remove_file(run.join("checkpoints/latest")).unwrap();
    let out = critic_cli(&["--resume", r]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("00000002"), "{err}");
    let whole = dir.path().join("whole");
    critic::run(&config(4), &whole, &AtomicBool::new(false), |_, _| {}).unwrap();
    let rows = |r: &Path| critic::run::progress::comparable_rows(&r.join("progress.csv")).unwrap();
    assert_eq!(rows(&run), rows(&whole));
    assert_eq!(
        std::fs::read(latest(&run).join(ACTOR_FILE)).unwrap(),
        std::fs::read(latest(&whole).join(ACTOR_FILE)).unwrap()
    );
}
