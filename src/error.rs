//! The error type of training, checkpoints and run folders, in a module of its own so that
//! every layer can name it without importing the trainer.
//!
//! Each variant is a kind of failure a caller can act on (match it); its message says what was
//! wrong and how to fix it. The error beneath it, where there is one (the operating system's
//! for [`TrainError::Io`]), is its [`std::error::Error::source`], and its message is part of
//! the variant's own, so printing only the top error loses nothing.

use std::path::{Path, PathBuf};

use critic_envs::EnvError;

use crate::algo::NonFinite;
use crate::config::ConfigError;

/// What can stop training, or loading and saving what it produced.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// The config is not valid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// An env failed (including a NaN observation or reward).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The config's device cannot be used here (its backend was not compiled in, or the
    /// machine has no such device).
    #[error(transparent)]
    Device(#[from] crate::device::DeviceError),
    /// A file or folder could not be created, read or written: the operating system's error is
    /// the source.
    #[error("cannot {action} {}: {source}", path.display())]
    Io {
        /// What was being done: `read`, `write`, `create`, `open`, `rename`, ...
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A file critic wrote is missing, truncated, corrupt, changed by hand, or of another
    /// format version; nothing was taken from it.
    #[error("{message}")]
    Corrupt {
        /// The file (or checkpoint folder).
        path: PathBuf,
        /// What is wrong with it, and what to do.
        message: String,
    },
    /// A run or checkpoint was saved with another config than the one it is resumed with, in
    /// a key a resume may not change (or with a larger `total_steps` than a resume asks for).
    #[error("{message}")]
    ConfigChanged {
        /// The run or checkpoint folder.
        path: PathBuf,
        /// The first key that differs (`gae_lambda`, `algo.value_steps`, `total_steps`, ...).
        key: String,
        /// The values on both sides, and what to do.
        message: String,
    },
    /// A checkpoint, a trained policy or an observation does not fit what it is used with:
    /// other observation or action spaces, other sizes.
    #[error("{0}")]
    Mismatch(String),
    /// The envs are not ones critic can train (an observation space that is not a Box).
    #[error("{0}")]
    Unsupported(String),
    /// A trainer's halves were called out of order: [`crate::Trainer::collect`] twice without
    /// an update, an update without its rollout, a checkpoint between the two halves.
    #[error("{0}")]
    CallOrder(String),
    /// A run folder cannot be used for what was asked (see [`RunFolderProblem`]).
    #[error("{message}")]
    RunFolder {
        /// The folder.
        dir: PathBuf,
        /// Which problem.
        problem: RunFolderProblem,
        /// What it is, and what to do.
        message: String,
    },
    /// Parameters or statistics turned non-finite; no checkpoint was written with them.
    #[error("{0}")]
    NonFiniteState(String),
    /// The operating system did not start the CPU threads a run computes on.
    #[error("cannot start {threads} CPU threads{purpose}: {source}")]
    Threads {
        /// How many.
        threads: usize,
        /// What for (empty, or ` for the critic's steps`).
        purpose: &'static str,
        /// Rayon's error.
        #[source]
        source: rayon::ThreadPoolBuildError,
    },
    /// A figure could not be drawn (feature `plots`).
    #[error("cannot draw the figure `{title}`: {message}")]
    Plot {
        /// The figure's title.
        title: String,
        /// The drawing library's error.
        message: String,
    },
    /// A loss or gradient turned NaN or infinite; nothing non-finite was applied or saved.
    #[error(
        "iteration {iteration}: {error}; the update stopped before applying it. {last_finite}. \
         Lower the learning rates (policy_lr, value_lr) or check the env's rewards"
    )]
    NonFinite {
        /// The iteration whose update failed.
        iteration: u64,
        /// What was not finite, and where.
        error: NonFinite,
        /// The losses of the last iteration that finished, as a sentence.
        last_finite: String,
    },
    /// A run stopped by an error, with what its run folder holds now.
    #[error("{error}\n{on_disk}")]
    Run {
        /// Why it stopped (shown in the message, so not repeated as the source).
        error: Box<TrainError>,
        /// What the run folder holds (the latest checkpoint, and how to resume).
        on_disk: String,
    },
}

/// Why a run folder cannot be used as asked ([`TrainError::RunFolder`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum RunFolderProblem {
    /// It is not a run folder (no `config.toml`), or not a folder at all.
    NotARunFolder,
    /// It is a checkpoint folder inside a run folder; resume the run folder.
    CheckpointFolder,
    /// It holds a run that was stopped before its first checkpoint.
    NoCheckpointYet,
    /// None of its checkpoints passes its checksums, and `latest` is gone.
    NoIntactCheckpoint,
    /// It was written by an older critic that saved no resume state.
    OldFormat,
    /// Its run has trained its `total_steps`; give a larger budget to extend it.
    Finished,
    /// Another process trains into it (it holds the folder's lock).
    Locked,
    /// It already holds a run, or other files, and a new run was asked for.
    NotEmpty,
    /// It is not a sweep or run folder `critic plot` can read.
    NoRuns,
    /// It was deleted or moved away while a run trained into it.
    Gone,
}

impl TrainError {
    /// [`TrainError::Io`] for `action` (`"read"`, `"write"`, ...) on `path`.
    pub(crate) fn io(action: &'static str, path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            action,
            path: path.to_path_buf(),
            source,
        }
    }

    /// [`TrainError::Corrupt`] of `path`.
    pub(crate) fn corrupt(path: &Path, message: impl Into<String>) -> Self {
        Self::Corrupt {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// [`TrainError::RunFolder`] of `dir`.
    pub(crate) fn run_folder(
        dir: &Path,
        problem: RunFolderProblem,
        message: impl Into<String>,
    ) -> Self {
        Self::RunFolder {
            dir: dir.to_path_buf(),
            problem,
            message: message.into(),
        }
    }
}
