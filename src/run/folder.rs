//! The run folder itself: created atomically, locked while a process trains into it, and a
//! `status.json` that says whether the run finished.

use std::fs::File;
use std::io::Write;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::error::{RunFolderProblem, TrainError};
use crate::run::checkpoint::CONFIG_FILE;

/// The lock file a training process holds (`flock`) for as long as it uses the folder.
pub const LOCK_FILE: &str = ".lock";
/// The run's state, for people and scripts.
pub const STATUS_FILE: &str = "status.json";

/// Where a run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    /// A process is training it, or was until it was killed (then the lock is free).
    Running,
    /// Stopped by a signal (Ctrl-C, SIGTERM, SIGHUP) after a checkpoint: resume it.
    Stopped,
    /// Stopped by an error; the last good checkpoint is kept: fix the cause and resume it.
    Failed,
    /// Trained for its `total_steps`.
    Finished,
}

/// The content of `status.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunStatus {
    /// Where the run stands.
    pub state: RunState,
    /// Iterations done at the latest checkpoint.
    pub checkpoint_iteration: u64,
    /// Env steps taken at the latest checkpoint.
    pub checkpoint_env_steps: u64,
    /// The run's `total_steps`.
    pub total_steps: u64,
    /// Why it stopped, or notes such as envs that started fresh episodes on a resume.
    #[serde(default)]
    pub notes: Vec<String>,
    /// The policy's gradient steps per iteration, for an update rule of your own
    /// ([`crate::PolicyUpdate::policy_steps`]; `critic plot` reads it, since config.toml cannot
    /// say). Absent for VPG and PPO, whose config says it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy_steps_per_iteration: Option<u64>,
}

/// Reads `status.json` of a run folder, if it has one.
pub fn read_status(dir: &Path) -> Option<RunStatus> {
    let text = std::fs::read_to_string(dir.join(STATUS_FILE)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Whether a process holds the lock of the run folder `dir` now (it trains the run). Opens the
/// lock file read-only and releases at once what it takes; `false` without a lock file.
pub fn is_locked(dir: &Path) -> bool {
    let Ok(file) = File::open(dir.join(LOCK_FILE)) else {
        return false;
    };
    // SAFETY: flock on a file descriptor we own; closing the file releases it.
    unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) != 0 }
}

/// Whether the run in `dir` was killed without a word: `status.json` says `running` but no
/// process holds the folder's lock (a SIGKILL, such as the kernel's OOM killer's, or a power
/// cut: the process had no chance to write its state). Its latest checkpoint resumes it.
pub fn was_killed(dir: &Path) -> bool {
    read_status(dir).is_some_and(|s| s.state == RunState::Running) && !is_locked(dir)
}

/// What can end a run so that [`was_killed`] holds: the causes a message names.
pub const KILLED_CAUSES: &str = "a SIGKILL (`kill -9`, or the kernel's out-of-memory killer: \
     `dmesg | grep -i oom` tells), a power cut, or an error the run could not record (a disk \
     too full even to update status.json: `df` tells)";

/// The sentence that tells a user a run was killed (see [`was_killed`]).
pub(crate) fn killed_note(checkpoint_iteration: u64) -> String {
    format!(
        "the run's last session ended without a chance to save (status.json said `running` but \
         no process held the run's lock): {KILLED_CAUSES}; the iterations after its latest \
         checkpoint (iteration {checkpoint_iteration}) are trained again"
    )
}

/// A run folder this process holds the lock of.
pub struct RunFolder {
    dir: PathBuf,
    /// Held: the `flock` lasts as long as the file is open (and ends if the process dies).
    _lock: FolderLock,
}

impl RunFolder {
    /// Takes `dir` for a new run: creates it (atomically: of two processes, one creates it),
    /// or takes it if it exists and is empty; then locks it. Refuses a folder that holds
    /// anything, or that another process holds.
    pub fn create_new(dir: &Path) -> Result<Self, TrainError> {
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| TrainError::io("create", parent, e))?;
        }
        match std::fs::create_dir(dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && dir.is_dir() => {}
            Err(e) => return Err(TrainError::io("create the run folder", dir, e)),
        }
        let folder = Self::lock(dir)?;
        let taken = std::fs::read_dir(dir)
            .map_err(|e| TrainError::io("read", dir, e))?
            .flatten()
            .any(|entry| entry.file_name() != LOCK_FILE);
        if taken {
            let what = if dir.join(CONFIG_FILE).exists() {
                format!(
                    "already holds a run; continue it with `critic --resume {}`, or choose \
                     another --out folder (critic never overwrites a run)",
                    dir.display()
                )
            } else {
                "is not empty; choose another --out folder (critic never overwrites files)".into()
            };
            return Err(TrainError::run_folder(
                dir,
                RunFolderProblem::NotEmpty,
                format!("{} {what}", dir.display()),
            ));
        }
        Ok(folder)
    }

    /// Takes the existing run folder `dir` (one with a `config.toml`) to continue it.
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        if !dir.join(CONFIG_FILE).is_file() {
            return Err(TrainError::run_folder(
                dir,
                RunFolderProblem::NotARunFolder,
                format!(
                    "{} is not a run folder (it has no {CONFIG_FILE}); --resume takes a folder a \
                     run was trained into",
                    dir.display()
                ),
            ));
        }
        Self::lock(dir)
    }

    fn lock(dir: &Path) -> Result<Self, TrainError> {
        let lock = FolderLock::take(dir, LOCK_GRACE, |holder| {
            format!(
                "{} is in use by another critic process (pid {holder}); wait for it to finish \
                 or stop it first",
                dir.display()
            )
        })?;
        remove_leftover_temporaries(dir);
        Ok(Self {
            dir: dir.to_path_buf(),
            _lock: lock,
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Writes `status.json`: as a new file renamed over the old one, or, where the disk is too
    /// full for a new file, over the old one in place (its blocks are allocated already), so
    /// that a run that fails on a full disk still records that it failed and is not taken
    /// later for one that was killed.
    pub fn write_status(&self, status: &RunStatus) -> Result<(), TrainError> {
        let path = self.dir.join(STATUS_FILE);
        let text = serde_json::to_string_pretty(status).expect("status serialises");
        let written = crate::fault::io_point("status-write")
            .and_then(|()| critic_envs::write_atomically(&path, text.as_bytes()));
        match written {
            Err(e) if e.kind() == std::io::ErrorKind::StorageFull => {
                overwrite_in_place(&path, text.as_bytes()).map_err(|_| e)
            }
            other => other,
        }
        .map_err(|e| TrainError::io("write", &path, e))
    }

    /// Removes the folder if it holds nothing but the lock (a run that failed before writing
    /// anything leaves no empty folder behind).
    pub fn remove_if_unused(self) {
        let unused = std::fs::read_dir(&self.dir)
            .is_ok_and(|entries| entries.flatten().all(|e| e.file_name() == LOCK_FILE));
        if unused {
            let _ = std::fs::remove_file(self.dir.join(LOCK_FILE));
            let _ = std::fs::remove_dir(&self.dir);
        }
    }
}

/// Writes `text` over the existing file `path` from its start, padded with spaces to the old
/// length (JSON allows trailing whitespace), and syncs it: the file's blocks are allocated
/// already, so this needs no free space where the text is no longer than a block. Not atomic:
/// the fallback of [`RunFolder::write_status`] for a full disk only.
fn overwrite_in_place(path: &Path, text: &[u8]) -> std::io::Result<()> {
    let mut file = std::fs::OpenOptions::new().write(true).open(path)?;
    let old_len = usize::try_from(file.metadata()?.len()).unwrap_or(usize::MAX);
    let mut padded = text.to_vec();
    padded.resize(padded.len().max(old_len), b' ');
    file.write_all(&padded)?;
    file.sync_all()
}

/// Creates a fresh run folder under `root` for `config` and returns it: `ALGO-ENV-seedSEED`
/// (`vpg50-CartPole-v1-seed1`), with `-2`, `-3`, ... added when that is taken. Creation is
/// atomic, so two processes started at once get two folders.
pub fn create_fresh_run_dir(root: &Path, config: &TrainConfig) -> Result<PathBuf, TrainError> {
    std::fs::create_dir_all(root).map_err(|e| TrainError::io("create", root, e))?;
    let base = format!(
        "{}-{}-seed{}",
        config.algo.label(),
        critic_envs::resolve_id(&config.env),
        config.seed
    );
    for k in 1u32.. {
        let dir = if k == 1 {
            root.join(&base)
        } else {
            root.join(format!("{base}-{k}"))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(TrainError::io("create the run folder", &dir, e)),
        }
    }
    unreachable!("some suffix is free")
}

/// Removes the temporary files (`.NAME.tmp-PID-N`) that an atomic write killed before its rename
/// left in `dir` (a kill -9 during the learning-curve redraw, say). Only for a folder whose
/// lock this process holds, so no other process is writing them.
fn remove_leftover_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(".tmp-") && entry.path().is_file() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// How long [`RunFolder`] waits for a lock that is held. A process of this program that forks a
/// child (any `Command::spawn`) shares its open lock with the child until the child's `exec`
/// closes it (the lock file is close-on-exec): a run that has just ended in this process, or in
/// one that spawned a child at that moment, can hold the lock for that instant. A real second
/// run holds it far longer and is still refused.
const LOCK_GRACE: std::time::Duration = std::time::Duration::from_secs(2);

#[doc(hidden)]
/// The lock of a folder (its [`LOCK_FILE`], `flock`ed) for as long as this value lives, and
/// however the process ends: a run folder's ([`RunFolder`]) or a sweep folder's. The file
/// names its holder, `PID on HOST`, for the message a second process gets.
pub struct FolderLock {
    _file: File,
}

impl FolderLock {
    /// Takes the lock of `dir`, waiting up to `grace` while another process holds it; then
    /// an error with the message `held` makes of the holder the lock file names (`PID on
    /// HOST`). On a filesystem without file locks, warns and goes on.
    pub fn take(
        dir: &Path,
        grace: std::time::Duration,
        held: impl FnOnce(&str) -> String,
    ) -> Result<Self, TrainError> {
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| TrainError::io("create the lock file", &path, e))?;
        match try_flock_for(&file, grace) {
            Lock::Taken => {}
            Lock::Held => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                return Err(TrainError::run_folder(
                    dir,
                    RunFolderProblem::Locked,
                    held(holder.trim()),
                ));
            }
            Lock::Unsupported(e) => eprintln!(
                "warning: the filesystem of {} does not support file locks ({e}): critic cannot \
                 stop a second process from using this folder at the same time; make sure only \
                 one does (the lock file names the last one: {})",
                dir.display(),
                path.display()
            ),
        }
        file.set_len(0)
            .and_then(|()| write!(file, "{} on {}", std::process::id(), hostname()))
            .map_err(|e| TrainError::io("write", &path, e))?;
        Ok(Self { _file: file })
    }
}

/// What a lock attempt found.
enum Lock {
    Taken,
    /// Another process holds it.
    Held,
    /// The filesystem has no file locks (some network filesystems): the error.
    Unsupported(std::io::Error),
}

/// `flock(LOCK_EX | LOCK_NB)` on `file`, retried for up to `grace` while another process
/// holds it.
fn try_flock_for(file: &std::fs::File, grace: std::time::Duration) -> Lock {
    let start = std::time::Instant::now();
    loop {
        // SAFETY: flock on a file descriptor we own.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
            return Lock::Taken;
        }
        let error = std::io::Error::last_os_error();
        if matches!(
            error.raw_os_error(),
            Some(libc::ENOLCK | libc::EOPNOTSUPP | libc::ENOSYS)
        ) {
            return Lock::Unsupported(error);
        }
        if start.elapsed() >= grace {
            return Lock::Held;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// This machine's host name (`?` where it cannot be read).
fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into buf.
    if unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } != 0 {
        return "?".into();
    }
    let end = buf.iter().position(|b| *b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_is_seen_and_a_running_status_without_one_is_a_killed_run() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        assert!(!is_locked(&run) && !was_killed(&run));
        let folder = RunFolder::create_new(&run).unwrap();
        assert!(is_locked(&run));
        let status = RunStatus {
            state: RunState::Running,
            checkpoint_iteration: 3,
            checkpoint_env_steps: 300,
            total_steps: 1000,
            notes: vec![],
            policy_steps_per_iteration: None,
        };
        std::fs::write(
            run.join(STATUS_FILE),
            serde_json::to_string(&status).unwrap(),
        )
        .unwrap();
        assert!(
            !was_killed(&run),
            "its process holds the lock: it is running"
        );
        drop(folder);
        assert!(!is_locked(&run));
        assert!(was_killed(&run));
        assert!(killed_note(3).contains("iteration 3"));
    }
}
