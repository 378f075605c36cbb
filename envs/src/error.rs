//! The error type of the env layer.

/// What can go wrong when making, resetting or stepping an env.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// No env of that name is known.
    #[error("unknown env `{name}`; known envs: {known}")]
    UnknownEnv {
        /// The name asked for.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// [`crate::register`] refused a name.
    #[error("cannot register the env `{name}`: {why}")]
    Register {
        /// The name.
        name: String,
        /// Why not.
        why: String,
    },
    /// The action does not belong to the env's action space.
    #[error("env `{env}`: invalid action: {reason}")]
    InvalidAction {
        /// The env's id.
        env: String,
        /// What was wrong.
        reason: String,
    },
    /// An observation or reward was NaN or infinite.
    #[error(
        "env `{env}` (vector index {index}) returned a non-finite {what} at step {step} of the run; \
         check the env's dynamics or the actions fed to it"
    )]
    NonFinite {
        /// The env's id.
        env: String,
        /// Which env of the vector (0 for a single env).
        index: usize,
        /// Env steps taken by this env since the run started.
        step: u64,
        /// `"observation"` or `"reward"`.
        what: &'static str,
    },
    /// `step` was called on an env whose episode has ended, or before `reset`.
    #[error("env `{env}`: step called {reason}; call reset first")]
    NeedsReset {
        /// The env's id.
        env: String,
        /// When it happened.
        reason: &'static str,
    },
    /// Envs of one vector do not share their spaces.
    #[error("vector env: env {index} (`{env}`) has {what} {found}, env 0 has {expected}")]
    SpaceMismatch {
        /// Index of the odd env.
        index: usize,
        /// Its id.
        env: String,
        /// `"observation space"` or `"action space"`.
        what: &'static str,
        /// Its space.
        found: String,
        /// Env 0's space.
        expected: String,
    },
    /// Asking for a Gymnasium env from a build without the `gymnasium` feature.
    #[error(
        "env `{0}` needs Gymnasium, but this build of critic has the `gymnasium` feature off; \
         rebuild with `--features gymnasium` (it is on by default)"
    )]
    GymnasiumDisabled(String),
    /// Python or Gymnasium could not be found or started.
    #[error("{0}")]
    Python(String),
    /// Saved statistics could not be read or written.
    #[error("{0}")]
    Io(String),
    /// Anything else an env reports.
    #[error("env `{env}`: {message}")]
    Other {
        /// The env's id.
        env: String,
        /// What happened.
        message: String,
    },
}
