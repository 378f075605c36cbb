//! Fault injection for the crash-safety tests.
//!
//! Setting `CRITIC_FAULT=NAME` (or `NAME:N`) makes the process kill itself with `SIGKILL` the
//! first (or `N`-th) time it passes the point `NAME`, as a crash or power cut would, so tests
//! can stop a run at an exact place, such as between writing a checkpoint and switching to it.
//! `CRITIC_FAULT=NAME:N:ENOSPC` makes the `N`-th pass of a write point ([`io_point`]) fail as a
//! full disk does instead, and `CRITIC_FAULT=NAME:N:FULL` makes that pass and every later pass
//! of any write point fail so, as a disk that stays full does. Without the variable each point
//! costs one read of a cached flag. `CRITIC_PACE_MS=N` ([`PACE_ENV_VAR`]) slows a run down
//! instead: it sleeps N ms after each iteration.
//!
//! Only builds with the cargo feature `fault-injection` (which `scripts/test.sh` turns on) have
//! the points; in every other build [`point`], [`io_point`] and [`pace`] do nothing, so a
//! program that embeds critic cannot be killed or slowed by a stray `CRITIC_FAULT` or
//! `CRITIC_PACE_MS` in its environment.

#[cfg(feature = "fault-injection")]
use std::sync::OnceLock;
#[cfg(feature = "fault-injection")]
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable that names the fault point.
pub const FAULT_ENV_VAR: &str = "CRITIC_FAULT";

/// The environment variable that paces a run: `CRITIC_PACE_MS=N` makes it sleep N ms after each
/// logged iteration ([`pace`]), so that a test can stretch a run of a few seconds of work over
/// the minutes a scheduler's signals need, leaving the cores free.
pub const PACE_ENV_VAR: &str = "CRITIC_PACE_MS";

#[cfg(feature = "fault-injection")]
struct Target {
    point: String,
    pass: u64,
    /// Whether the pass fails as a full disk (rather than killing the process).
    full_disk: bool,
    /// Whether every later pass of any write point fails as a full disk too.
    stays_full: bool,
}

#[cfg(feature = "fault-injection")]
static TARGET: OnceLock<Option<Target>> = OnceLock::new();
#[cfg(feature = "fault-injection")]
static PASSES: AtomicU64 = AtomicU64::new(0);
/// Set once a `FULL` target was hit: the disk stays full.
#[cfg(feature = "fault-injection")]
static DISK_FULL: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Kills the process here if `CRITIC_FAULT` names this point (and this is the N-th pass); a
/// no-op without the `fault-injection` feature.
#[cfg(not(feature = "fault-injection"))]
#[inline(always)]
pub fn point(_name: &str) {}

/// A write point: fails with "No space left on device" here if `CRITIC_FAULT` names this point
/// with `ENOSPC` (and this is the N-th pass), kills the process if it names it without; a no-op
/// without the `fault-injection` feature.
#[cfg(not(feature = "fault-injection"))]
#[inline(always)]
pub fn io_point(_name: &str) -> std::io::Result<()> {
    Ok(())
}

/// Sleeps for `CRITIC_PACE_MS` milliseconds where that is set; a no-op without the
/// `fault-injection` feature.
#[cfg(not(feature = "fault-injection"))]
#[inline(always)]
pub fn pace() {}

/// Sleeps for `CRITIC_PACE_MS` milliseconds where that is set.
#[cfg(feature = "fault-injection")]
pub fn pace() {
    static PACE: OnceLock<Option<std::time::Duration>> = OnceLock::new();
    let pace = PACE.get_or_init(|| {
        let ms = std::env::var(PACE_ENV_VAR).ok()?.parse().ok()?;
        Some(std::time::Duration::from_millis(ms))
    });
    if let Some(pace) = pace {
        std::thread::sleep(*pace);
    }
}

/// Whether this pass of the point `name` is the one `CRITIC_FAULT` names; with whether it is
/// to fail as a full disk.
#[cfg(feature = "fault-injection")]
fn hit(name: &str) -> Option<bool> {
    let target = TARGET.get_or_init(|| {
        let spec = std::env::var(FAULT_ENV_VAR).ok()?;
        let mut parts = spec.split(':');
        let point = parts.next()?.to_string();
        let pass = parts.next().and_then(|n| n.parse().ok()).unwrap_or(1);
        let mode = parts.next();
        Some(Target {
            point,
            pass,
            full_disk: matches!(mode, Some("ENOSPC" | "FULL")),
            stays_full: mode == Some("FULL"),
        })
    });
    let target = target.as_ref()?;
    let hit = target.point == name && PASSES.fetch_add(1, Ordering::SeqCst) + 1 == target.pass;
    if hit && target.stays_full {
        DISK_FULL.store(true, Ordering::SeqCst);
    }
    hit.then_some(target.full_disk)
}

#[cfg(feature = "fault-injection")]
fn kill() {
    // SAFETY: raising a signal on our own process.
    unsafe {
        libc::raise(libc::SIGKILL);
    }
}

/// Kills the process here if `CRITIC_FAULT` names this point (and this is the N-th pass).
#[cfg(feature = "fault-injection")]
pub fn point(name: &str) {
    if hit(name).is_some() {
        kill();
    }
}

/// A write point: fails with "No space left on device" here if `CRITIC_FAULT` names this point
/// with `ENOSPC` (and this is the N-th pass), kills the process if it names it without.
#[cfg(feature = "fault-injection")]
pub fn io_point(name: &str) -> std::io::Result<()> {
    let hit = hit(name);
    if DISK_FULL.load(Ordering::SeqCst) {
        return Err(std::io::Error::from_raw_os_error(libc::ENOSPC));
    }
    match hit {
        Some(true) => Err(std::io::Error::from_raw_os_error(libc::ENOSPC)),
        Some(false) => {
            kill();
            Ok(())
        }
        None => Ok(()),
    }
}
