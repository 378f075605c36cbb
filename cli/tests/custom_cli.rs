//! A binary of the user's own that registers an env and calls `critic_cli::main()`
//! (cli/examples/custom_cli.rs) trains it, evaluates it and sweeps over it.

use std::path::PathBuf;
use std::process::Command;

/// The example binary, built beside `critic` by `cargo test`.
fn custom_cli() -> PathBuf {
    let critic = PathBuf::from(env!("CARGO_BIN_EXE_critic"));
    critic.parent().unwrap().join("examples").join("custom_cli")
}

fn ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?} failed:\n{text}");
    text
}

#[test]
fn a_registered_env_gets_the_command_line_and_sweeps() {
    let bin = custom_cli();
    assert!(bin.is_file(), "{} is not built", bin.display());
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let text = ok(Command::new(&bin)
        .args(["--env", "Reach-v0", "--total-steps", "4096", "--out"])
        .arg(&run));
    assert!(
        text.contains("env Reach-v0: registered by this program"),
        "{text}"
    );
    assert!(run.join("checkpoints/latest").is_file());
    let text = ok(Command::new(&bin)
        .args(["--evaluate"])
        .arg(&run)
        .args(["--episodes", "2"]));
    assert!(text.contains("Reach-v0"), "{text}");
    assert!(
        ok(Command::new(&bin).arg("--list-envs"))
            .lines()
            .any(|l| l == "Reach-v0")
    );

    let sweep = dir.path().join("sweep");
    ok(Command::new(&bin)
        .args([
            "sweep", "--envs", "Reach-v0", "--algos", "vpg:5", "--seeds", "1-2",
        ])
        .args(["--total-steps", "2048", "--jobs", "2", "--out"])
        .arg(&sweep));
    for seed in [1, 2] {
        let status = std::fs::read_to_string(
            sweep.join(format!("runs/vpg5-Reach-v0-seed{seed}/status.json")),
        )
        .unwrap();
        assert!(status.contains("\"finished\""), "{status}");
    }
    // The plain `critic` does not know the env.
    let out = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(["--env", "Reach-v0", "--total-steps", "64", "--out"])
        .arg(dir.path().join("plain"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("unknown env `Reach-v0`"),
        "{err}"
    );
}
