//! Training on Gymnasium's real MuJoCo Hopper-v5 through the CLI, as a user runs it. Needs the
//! venv of requirements.txt (`bash scripts/setup-python.sh`, which `scripts/test.sh` runs).
#![cfg(feature = "gymnasium")]

use std::process::Command;

#[test]
fn a_short_vpg_run_on_hopper_v5_completes_and_writes_its_csv() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args([
            "--algo",
            "vpg",
            "--value-steps",
            "5",
            "--env",
            "Hopper",
            "--total-steps",
            "4096",
        ])
        .arg("--out")
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("gymnasium 1.2.3"), "{stderr}");
    let csv = std::fs::read_to_string(out.join("progress.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(rows[2].starts_with("2,4096,"), "{}", rows[2]);
    let checkpoint = critic::checkpoint::latest(&out).unwrap().unwrap();
    let spaces = critic::checkpoint::load_spaces(&checkpoint).unwrap();
    assert_eq!(
        (spaces.observation.flat_dim(), spaces.action.flat_dim()),
        (11, 3)
    );
    assert!(checkpoint.join("actor.bpk").is_file() && checkpoint.join("normalizer.json").is_file());
}

#[test]
fn a_missing_venv_says_what_to_run() {
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args([
            "--env",
            "Hopper",
            "--total-steps",
            "10",
            "--python-venv",
            "/nonexistent/venv",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("/nonexistent/venv") && stderr.contains("setup-python.sh"),
        "{stderr}"
    );
}
