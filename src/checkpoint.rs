//! Saving and loading what a run produces: actor, critic, normaliser statistics and spaces.
//!
//! Files in a run folder (each written to a temporary name and renamed, so a crash mid-save
//! leaves the previous checkpoint intact):
//! - `actor.bpk`, `critic.bpk`: Burn module files (burnpack);
//! - `normalizer.json`: the observation statistics (absent when normalisation is off);
//! - `spaces.json`: the observation and action spaces the networks were built for;
//! - `config.toml`: the resolved config (written by [`crate::run`]).

use std::path::{Path, PathBuf};

use burn::module::Module;
use critic_envs::{ObsNormalizer, Space};
use serde::{Deserialize, Serialize};

use crate::nn::{Actor, Critic};
use crate::trainer::TrainError;

/// File names inside a run folder.
pub const ACTOR_FILE: &str = "actor.bpk";
/// The critic's file.
pub const CRITIC_FILE: &str = "critic.bpk";
/// The normaliser's file.
pub const NORMALIZER_FILE: &str = "normalizer.json";
/// The spaces' file.
pub const SPACES_FILE: &str = "spaces.json";

/// The spaces a policy was trained on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spaces {
    /// Observation space.
    pub observation: Space,
    /// Action space.
    pub action: Space,
}

fn tmp(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

fn io(what: &str, path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io(format!("cannot {what} {}: {e}", path.display()))
}

fn save_module<M: Module>(module: M, path: &Path) -> Result<(), TrainError> {
    let t = tmp(path);
    module
        .save_file(&t)
        .map_err(|e| io("write", &t, format!("{e:?}")))?;
    std::fs::rename(&t, path).map_err(|e| io("write", path, e))
}

/// Writes actor, critic and (when `with_normalizer`) the normaliser into `dir`.
pub fn save(
    dir: &Path,
    actor: &Actor,
    critic: &Critic,
    normalizer: &ObsNormalizer,
    with_normalizer: bool,
) -> Result<(), TrainError> {
    std::fs::create_dir_all(dir).map_err(|e| io("create", dir, e))?;
    save_module(actor.clone(), &dir.join(ACTOR_FILE))?;
    save_module(critic.clone(), &dir.join(CRITIC_FILE))?;
    if with_normalizer {
        normalizer.save(&dir.join(NORMALIZER_FILE))?;
    }
    Ok(())
}

/// Writes `spaces.json`.
pub fn save_spaces(dir: &Path, spaces: &Spaces) -> Result<(), TrainError> {
    let path = dir.join(SPACES_FILE);
    let text = serde_json::to_string_pretty(spaces).expect("spaces serialise");
    critic_envs::write_atomically(&path, text.as_bytes()).map_err(|e| io("write", &path, e))
}

/// Reads `spaces.json`.
pub fn load_spaces(dir: &Path) -> Result<Spaces, TrainError> {
    let path = dir.join(SPACES_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| io("read", &path, e))?;
    serde_json::from_str(&text).map_err(|e| io("parse", &path, e))
}

/// Loads weights from `path` into `module`, which must have the same architecture.
pub fn load_module<M: Module>(module: M, path: &Path) -> Result<M, TrainError> {
    if !path.exists() {
        return Err(TrainError::Io(format!(
            "checkpoint file {} does not exist",
            path.display()
        )));
    }
    module.try_load_file(path).map_err(|e| {
        TrainError::Io(format!(
            "{} is not a valid checkpoint for this network (corrupt, truncated, or saved from another architecture): {e:?}",
            path.display()
        ))
    })
}
