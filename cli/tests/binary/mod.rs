//! Running the `critic` binary from a test.

use std::process::Command;

/// Runs `critic ARGS`: its exit code (-1 when a signal ended it), stdout and stderr.
pub fn critic(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}
