//! A run checkpointed on one CPU resumes on another. `tests/fixtures/checkpointed-run` is a
//! finished two-iteration CartPole-v1 run (VPG-5, one hidden layer of 16 units, batch 256)
//! trained and checkpointed on the reference machine (an AMD EPYC of family 23, AVX2 without
//! AVX-512), by `critic --config tests/fixtures/checkpointed-run/config.toml --out DIR` with
//! `total_steps = 512`. On whatever CPU runs this test, its checkpoint verifies, loads and trains
//! on: extended to four iterations, the first two rows stay as they were and two more follow.
//!
//! Whether the new rows are those an uninterrupted run gives depends on the CPU: the test
//! trains the two iterations from the start, and where its rows are the fixture's to the byte (a
//! CPU that rounds as the reference machine does), the resumed rows must be those of a
//! four-iteration run too. On a CPU
//! that rounds otherwise the run continues, not bit for bit (docs/checkpoints.md, "Across
//! machines"), and the test says so.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use critic::TrainConfig;
use critic::run::progress::comparable_rows;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn a_checkpoint_from_another_cpu_resumes_and_trains_on() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/checkpointed-run");
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    copy_dir(&fixture, &run);
    let committed = comparable_rows(&run.join("progress.csv")).unwrap();
    assert_eq!(committed.len(), 3, "the header and two iterations");

    let mut config = TrainConfig::load_complete(&run.join("config.toml")).unwrap();
    config.total_steps *= 2;
    let stop = AtomicBool::new(false);
    let summary = critic::resume(&config, &run, &stop, |_, _| {}).unwrap();
    assert_eq!((summary.iterations, summary.env_steps), (4, 1024));
    assert!(summary.recent_return.is_some_and(f64::is_finite));
    let resumed = comparable_rows(&run.join("progress.csv")).unwrap();
    assert_eq!(resumed.len(), 5, "{resumed:#?}");
    assert_eq!(
        resumed[..3],
        committed[..],
        "the checkpointed rows are kept"
    );
    let status = critic::run::read_status(&run).unwrap();
    assert_eq!(status.checkpoint_iteration, 4);

    // The same two iterations from the start, and the four-iteration run uninterrupted (its
    // second row has no evaluation, which the extended run's has: the shorter run's end).
    let fresh = |steps: u64, name: &str| {
        let config = TrainConfig {
            total_steps: steps,
            ..config.clone()
        };
        critic::run(&config, &dir.path().join(name), &stop, |_, _| {}).unwrap();
        comparable_rows(&dir.path().join(name).join("progress.csv")).unwrap()
    };
    if fresh(512, "short") == committed {
        let long = fresh(1024, "long");
        assert_eq!(
            resumed[3..],
            long[3..],
            "this CPU rounds as the reference machine does"
        );
    } else {
        println!(
            "this CPU rounds otherwise than the reference machine: the resumed run goes on, \
             not bit for bit"
        );
    }
}
