//! Gymnasium-style environments for critic, free of any deep-learning framework.
//!
//! Conventions, as in Gymnasium 1.x:
//! - [`Env::reset`] takes an optional seed; a seed re-seeds the env's own RNG, `None` continues it.
//! - [`Env::step`] returns a [`Step`]: the next observation, the reward, and two separate flags.
//!   `terminated` means the MDP reached a terminal state (the value of the next state is 0);
//!   `truncated` means the episode was cut short (a time limit), so the next state still has a
//!   value. Both may be true at once; then the episode terminated.
//! - Observations are flat `f64` vectors (MuJoCo observations are `float64`), row-major.
//! - [`VecEnv`] steps N envs, resets each one as soon as its episode ends, and hands back the
//!   episode's final observation so a learner can bootstrap a truncation.
//! - [`Env::render`] gives an RGB [`Frame`] of the current state; [`video`] records episodes
//!   and writes them as GIFs.
#![warn(missing_docs)]

mod checker;
pub mod classic;
mod env;
mod error;
#[cfg(feature = "gymnasium")]
pub mod gymnasium;
mod normalize;
mod registry;
mod render;
mod space;
mod vec_env;
pub mod video;
pub mod wrappers;

pub use checker::check_env;
pub use env::{Action, Env, EnvState, EpisodeStats, Frame, Info, Reset, Step};
pub use error::EnvError;
pub use normalize::{ObsNormalizer, RunningMeanStd};
pub use registry::{
    EnvSpec, MUJOCO_SHORT_NAMES, NATIVE_ENVS, is_native, known_env_ids, make, make_for_render,
    make_vec, resolve_id,
};
pub use space::{BoxSpace, Space};
pub use vec_env::{VecEnv, VecEnvState, VecStep, check_observation, check_step, env_seeds};

/// Writes `bytes` to `path` through a temporary file and a rename, so that a crash never leaves
/// a half-written file where a good one was.
pub fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}
