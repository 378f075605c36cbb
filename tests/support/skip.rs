//! A test that cannot run on this machine says so with [`skipped`] and passes. cargo hides a
//! passing test's output, so the line also goes to the file that `$CRITIC_SKIP_LOG` names:
//! `scripts/test.sh` collects the whole suite's skips there, lists them at its end, and fails
//! the run as root when what is missing is something it installs itself.
//!
//! Shared by the test crates of the workspace (`#[path]` from `cli/tests` and `envs/tests`).

use std::io::Write;

/// Prints `SKIPPED [component] what: reason` and appends the line to `$CRITIC_SKIP_LOG`, if
/// set. `component` names what is missing, one word (`vulkan`, `opengl`, `slurm`,
/// `tensorboard`, `tmpfs`).
pub fn skipped(component: &str, what: &str, reason: &str) {
    let line = format!("SKIPPED [{component}] {what}: {reason}").replace('\n', " ");
    println!("{line}");
    if let Some(path) = std::env::var_os("CRITIC_SKIP_LOG") {
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .unwrap_or_else(|e| panic!("CRITIC_SKIP_LOG={}: {e}", path.display()));
        // One write of the whole line: O_APPEND keeps concurrent tests' lines apart.
        log.write_all(format!("{line}\n").as_bytes())
            .unwrap_or_else(|e| panic!("CRITIC_SKIP_LOG={}: {e}", path.display()));
    }
}
