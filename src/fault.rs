//! Fault injection for the crash-safety tests.
//!
//! Setting `CRITIC_FAULT=NAME` (or `NAME:N`) makes the process kill itself with `SIGKILL` the
//! first (or `N`-th) time it passes the point `NAME`, as a crash or power cut would, so tests
//! can stop a run at an exact place, such as between writing a checkpoint and switching to it.
//! Without the variable each point costs one read of a cached flag.
//!
//! Only builds with the cargo feature `fault-injection` (which `scripts/test.sh` turns on) have
//! the points; in every other build [`point`] does nothing, so a program that embeds critic
//! cannot be killed by a stray `CRITIC_FAULT` in its environment.

#[cfg(feature = "fault-injection")]
use std::sync::OnceLock;
#[cfg(feature = "fault-injection")]
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable that names the fault point.
pub const FAULT_ENV_VAR: &str = "CRITIC_FAULT";

#[cfg(feature = "fault-injection")]
static TARGET: OnceLock<Option<(String, u64)>> = OnceLock::new();
#[cfg(feature = "fault-injection")]
static PASSES: AtomicU64 = AtomicU64::new(0);

/// Kills the process here if `CRITIC_FAULT` names this point (and this is the N-th pass); a
/// no-op without the `fault-injection` feature.
#[cfg(not(feature = "fault-injection"))]
#[inline(always)]
pub fn point(_name: &str) {}

/// Kills the process here if `CRITIC_FAULT` names this point (and this is the N-th pass).
#[cfg(feature = "fault-injection")]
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
