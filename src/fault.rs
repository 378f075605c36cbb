//! Fault injection for the crash-safety tests.
//!
//! Setting `CRITIC_FAULT=NAME` (or `NAME:N`) makes the process kill itself with `SIGKILL` the
//! first (or `N`-th) time it passes the point `NAME`, as a crash or power cut would, so tests
//! can stop a run at an exact place, such as between writing a checkpoint and switching to it.
//! Without the variable each point costs one read of a cached flag.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable that names the fault point.
pub const FAULT_ENV_VAR: &str = "CRITIC_FAULT";

static TARGET: OnceLock<Option<(String, u64)>> = OnceLock::new();
static PASSES: AtomicU64 = AtomicU64::new(0);

/// Kills the process here if `CRITIC_FAULT` names this point (and this is the N-th pass).
pub fn point(name: &str) {
    let target = TARGET.get_or_init(|| {
        let spec = std::env::var(FAULT_ENV_VAR).ok()?;
        let (point, n) = spec.split_once(':').unwrap_or((&spec, "1"));
        Some((point.to_string(), n.parse().unwrap_or(1)))
    });
    if let Some((point, n)) = target
        && point == name
        && PASSES.fetch_add(1, Ordering::SeqCst) + 1 == *n
    {
        // SAFETY: raising a signal on our own process.
        unsafe {
            libc::raise(libc::SIGKILL);
        }
    }
}
