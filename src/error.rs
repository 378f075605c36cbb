//! The error type of training, checkpoints and run folders, in a module of its own so that
//! every layer can name it without importing the trainer.

use critic_envs::EnvError;

use crate::algo::NonFinite;
use crate::config::ConfigError;

/// What can stop training, or loading and saving what it produced.
#[derive(Debug, thiserror::Error)]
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
    /// The envs do not fit the config or each other.
    #[error("{0}")]
    Setup(String),
    /// A run folder or checkpoint could not be written or read.
    #[error("{0}")]
    Io(String),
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
        /// Why it stopped.
        error: Box<TrainError>,
        /// What the run folder holds (the latest checkpoint, and how to resume).
        on_disk: String,
    },
}
