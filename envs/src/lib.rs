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
#[cfg(feature = "mujoco")]
pub mod mujoco;
mod normalize;
mod registry;
mod render;
mod space;
mod step_pool;
mod vec_env;
pub mod video;
pub mod wrappers;

pub use checker::check_env;
pub use env::{Action, Env, EnvState, EpisodeStats, Frame, Info, Reset, Step};
pub use error::EnvError;
pub use normalize::{ObsNormalizer, RunningMeanStd};
pub use registry::{
    EnvFactory, EnvKind, EnvSpec, GYMNASIUM_PREFIX, MUJOCO_MAX_EPISODE_STEPS, MUJOCO_SHORT_NAMES,
    NATIVE_ENVS, env_kind, is_classic, is_native, is_registered, known_env_ids, make,
    make_for_render, make_vec, register, resolve_id, task_id,
};
pub use space::{BoxSpace, Space};
pub use vec_env::{VecEnv, VecEnvState, VecStep, check_observation, check_step, env_seeds};

/// Writes `bytes` to `path` atomically and durably: a temporary file in the same folder (named
/// after the process and a count of this process's writes, so two writers, threads of one
/// process included, never share one), fsync, rename over `path`, fsync of the folder. A crash
/// or a full disk leaves the old file or the new one, never a mix, and no temporary file is left
/// behind on an error.
pub fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => std::path::Path::new("."),
    };
    let name = path
        .file_name()
        .map_or("file".into(), |n| n.to_string_lossy());
    let tmp = dir.join(format!(
        ".{name}.tmp-{}-{}",
        std::process::id(),
        WRITES.fetch_add(1, Ordering::Relaxed)
    ));
    let written = (|| {
        let mut f = std::fs::File::create_new(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    std::fs::File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    #[test]
    fn threads_writing_one_file_atomically_never_tear_it_or_fail() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("status.json");
        std::thread::scope(|scope| {
            for t in 0..4u8 {
                let path = &path;
                scope.spawn(move || {
                    let content = vec![b'a' + t; 4096];
                    for _ in 0..200 {
                        super::write_atomically(path, &content).unwrap();
                    }
                });
            }
        });
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len(), 4096);
        assert!(bytes.iter().all(|&b| b == bytes[0]), "a torn file");
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            vec!["status.json".to_string()],
            "temporary files left"
        );
    }
}
