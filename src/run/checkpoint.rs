//! Checkpoints: every piece of state a run's next iteration depends on, in one folder, and the
//! crash-safe way a run folder switches from one checkpoint to the next.
//!
//! A checkpoint folder is self-contained ([`TrainedPolicy::load`](crate::TrainedPolicy::load) and
//! [`Trainer::restore`](crate::Trainer::restore) need nothing else):
//! - `config.toml`: the run's resolved config;
//! - `spaces.json`: the observation and action spaces the networks were built for;
//! - `actor.bpk`, `critic.bpk`: the networks (Burn module files, burnpack);
//! - `actor_adam.bpk`, `critic_adam.bpk`: the two Adam states (moments and step counts);
//! - `normalizer.json`: the observation normaliser's running statistics;
//! - `trainer.json`: iteration and env-step counters, the action and minibatch RNG positions,
//!   the current (normalised) observations, the recent-return window, the last finite losses;
//! - `envs.json`: the vector env's state: per-env step counters and episode accumulators, and
//!   each env's own state (physics, RNG, time-limit counter) where the env can save it;
//! - `checksums.json`: every other file's size and CRC-32C, written last and checked before a
//!   load ([`crate::run::checksums`]).
//!
//! In a run folder, checkpoints live in `checkpoints/NNNNNNNN/` (the iteration, zero-padded),
//! and `checkpoints/latest` names the current one. A new checkpoint is written into a
//! temporary folder, every file and the folder are fsynced, the folder is renamed to its final
//! name, and only then is `latest` replaced (write, fsync, rename, fsync the folder). A crash
//! at any instant therefore leaves `latest` naming a complete checkpoint, the previous one or
//! the new one. After the switch, checkpoints older than the previous one are removed: the run
//! keeps two, so that a corrupted latest checkpoint costs one interval, not the run.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::OptimizerRecord;
use burn::tensor::Tensor;
use critic_envs::Space;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{RunFolderProblem, TrainError};

/// The config's file, in a run folder and in each checkpoint.
pub const CONFIG_FILE: &str = "config.toml";
/// The actor's file.
pub const ACTOR_FILE: &str = "actor.bpk";
/// The critic's file.
pub const CRITIC_FILE: &str = "critic.bpk";
/// The actor's Adam state.
pub const ACTOR_ADAM_FILE: &str = "actor_adam.bpk";
/// The critic's Adam state.
pub const CRITIC_ADAM_FILE: &str = "critic_adam.bpk";
/// The normaliser's file.
pub const NORMALIZER_FILE: &str = "normalizer.json";
/// The spaces' file.
pub const SPACES_FILE: &str = "spaces.json";
/// The trainer's counters, RNGs and rollout state.
pub const TRAINER_FILE: &str = "trainer.json";
/// The vector env's state.
pub const ENVS_FILE: &str = "envs.json";
/// The folder of a run folder that holds its checkpoints.
pub const CHECKPOINTS_DIR: &str = "checkpoints";
/// The file in [`CHECKPOINTS_DIR`] that names the current checkpoint.
pub const LATEST_FILE: &str = "latest";

/// The spaces a policy was trained on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spaces {
    /// Observation space.
    pub observation: Space,
    /// Action space.
    pub action: Space,
}

/// The position of a ChaCha RNG: its seed, stream and word position, which restore it exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct RngState {
    /// The 32-byte seed, hex.
    pub seed: String,
    /// The stream.
    pub stream: u64,
    /// The word position (a u128, in decimal).
    pub word_pos: String,
}

impl RngState {
    /// The position of `rng`.
    pub fn of(rng: &ChaCha8Rng) -> Self {
        Self {
            seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    /// The RNG at this position.
    pub fn restore(&self) -> Result<ChaCha8Rng, String> {
        use rand::SeedableRng;
        let bytes: Vec<u8> = (0..self.seed.len())
            .step_by(2)
            .map(|i| {
                self.seed
                    .get(i..i + 2)
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
            })
            .collect::<Option<_>>()
            .ok_or("an RNG seed is not hex")?;
        let seed: [u8; 32] = bytes
            .try_into()
            .map_err(|_| "an RNG seed does not have 32 bytes")?;
        let word_pos: u128 = self
            .word_pos
            .parse()
            .map_err(|_| "an RNG word position is not a number")?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(word_pos);
        Ok(rng)
    }
}

/// [`TrainError::Io`] of an error that is not the operating system's (Burn's, serde's).
pub(crate) fn io_other(action: &'static str, path: &Path, e: impl std::fmt::Debug) -> TrainError {
    TrainError::io(action, path, std::io::Error::other(format!("{e:?}")))
}

/// Flushes a file's data to disk.
pub(crate) fn fsync_file(path: &Path) -> Result<(), TrainError> {
    File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| TrainError::io("sync", path, e))
}

/// Flushes a folder's entries (creations, renames) to disk.
pub(crate) fn fsync_dir(dir: &Path) -> Result<(), TrainError> {
    File::open(dir)
        .and_then(|f| f.sync_all())
        .map_err(|e| TrainError::io("sync", dir, e))
}

#[doc(hidden)]
/// [`critic_envs::write_atomically`] (durable and atomic), with critic's error.
pub fn write_durably(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    critic_envs::write_atomically(path, bytes).map_err(|e| TrainError::io("write", path, e))
}

/// Writes a new file in a checkpoint folder being built (fsynced; the folder is renamed into
/// place later, so no rename is needed here).
pub(crate) fn write_new(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    (|| {
        let mut f = File::create_new(path)?;
        f.write_all(bytes)?;
        f.sync_all()
    })()
    .map_err(|e| TrainError::io("write", path, e))
}

/// Serialises `value` as pretty JSON into a new file.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| TrainError::io("serialise", path, std::io::Error::other(e)))?;
    write_new(path, text.as_bytes())
}

/// Reads JSON written by [`write_json`].
pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            TrainError::corrupt(
                path,
                format!("checkpoint file {} does not exist", path.display()),
            )
        } else {
            TrainError::io("read", path, e)
        }
    })?;
    serde_json::from_str(&text).map_err(|e| {
        TrainError::corrupt(
            path,
            format!(
                "{} is not a valid checkpoint file (truncated or corrupt): {e}",
                path.display()
            ),
        )
    })
}

/// Whether every parameter of `module` is finite.
pub(crate) fn all_finite<M: Module>(module: &M) -> bool {
    struct Check(bool);
    impl ModuleVisitor for Check {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if self.0 {
                self.0 = crate::tensor::to_f32s(param.val())
                    .iter()
                    .all(|x| x.is_finite());
            }
        }
    }
    let mut check = Check(true);
    module.visit(&mut check);
    check.0
}

/// Saves `module` into a new file at `path`, refusing non-finite parameters.
pub(crate) fn save_module<M: Module>(
    module: &M,
    name: &str,
    path: &Path,
) -> Result<(), TrainError> {
    if !all_finite(module) {
        return Err(TrainError::NonFiniteState(format!(
            "the {name} has non-finite parameters; not writing {}",
            path.display()
        )));
    }
    module
        .clone()
        .save_file(path)
        .map_err(|e| io_other("write", path, e))?;
    fsync_file(path)
}

/// Writes an optimizer state into a new file at `path`, its tensors sorted by name.
///
/// Burn writes a record's tensors in the iteration order of a `HashMap`, which changes from
/// process to process; sorting makes two identical states give identical files.
pub(crate) fn save_optimizer(record: OptimizerRecord, path: &Path) -> Result<(), TrainError> {
    let fail = |e: String| io_other("write", path, e);
    let bytes = record.into_bytes().map_err(|e| fail(format!("{e:?}")))?;
    let reader = burn_pack::Reader::from_bytes(bytes).map_err(|e| fail(format!("{e:?}")))?;
    let scalars = reader.scalars().clone();
    let metadata = reader.metadata().clone();
    let mut tensors = reader
        .into_tensors()
        .map_err(|e| fail(format!("{e:?}")))?
        .into_iter()
        .map(|t| t.into_parts())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| fail(format!("{e:?}")))?;
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let tensors = tensors
        .into_iter()
        .map(|(name, dtype, shape, id, bytes)| {
            burn_pack::Tensor::new(name, dtype, shape, id, bytes)
        })
        .collect();
    let mut writer = burn_pack::Writer::new(tensors);
    for (key, value) in &scalars {
        writer = writer.with_scalar(key, *value);
    }
    for (key, value) in &metadata {
        writer = writer.with_metadata(key, value);
    }
    let bytes = writer.into_bytes().map_err(|e| fail(format!("{e:?}")))?;
    write_new(path, &bytes)
}

/// Writes `spaces.json` into a new checkpoint folder.
pub(crate) fn save_spaces(dir: &Path, spaces: &Spaces) -> Result<(), TrainError> {
    write_json(&dir.join(SPACES_FILE), spaces)
}

/// Reads `spaces.json` of a checkpoint folder.
pub fn load_spaces(dir: &Path) -> Result<Spaces, TrainError> {
    read_json(&dir.join(SPACES_FILE))
}

/// Loads weights from `path` into `module`, which must have the same architecture.
pub fn load_module<M: Module>(module: M, path: &Path) -> Result<M, TrainError> {
    if !path.exists() {
        return Err(TrainError::corrupt(
            path,
            format!("checkpoint file {} does not exist", path.display()),
        ));
    }
    module.try_load_file(path).map_err(|e| {
        TrainError::corrupt(
            path,
            format!(
                "{} is not a valid checkpoint for this network (corrupt, truncated, or saved \
                 from another architecture): {e:?}",
                path.display()
            ),
        )
    })
}

/// The first key (dotted) in which the config of the checkpoint folder `checkpoint` differs
/// from the run's `config.toml` in `run_dir`, but for what a resume may change: `Some` for a
/// checkpoint copied in from another run. `None` when they agree, or when either cannot be
/// read (the loaders name that).
pub(crate) fn foreign_key(checkpoint: &Path, run_dir: &Path) -> Option<String> {
    let run = crate::TrainConfig::load_complete(&run_dir.join(CONFIG_FILE)).ok()?;
    let mut saved = crate::TrainConfig::load_complete(&checkpoint.join(CONFIG_FILE)).ok()?;
    // The same task through another implementation (`Hopper`, `gym:Hopper`) is the same run.
    if critic_envs::task_id(&saved.env) == critic_envs::task_id(&run.env) {
        saved.env = run.env.clone();
    }
    crate::config::first_difference(&saved, &run, &crate::train::resume_may_change())
}

/// An error unless the checkpoint folder `checkpoint` of the run folder `run_dir` is the run's
/// own (see [`foreign_key`]).
pub(crate) fn check_own(checkpoint: &Path, run_dir: &Path) -> Result<(), TrainError> {
    match foreign_key(checkpoint, run_dir) {
        None => Ok(()),
        Some(key) => Err(TrainError::corrupt(
            &checkpoint.join(CONFIG_FILE),
            format!(
                "the checkpoint {} is not this run's: its `{key}` differs from {}'s config.toml \
                 (it was copied in from another run); remove it, or evaluate it on its own \
                 (`critic --evaluate {}`)",
                checkpoint.display(),
                run_dir.display(),
                checkpoint.display()
            ),
        )),
    }
}

/// The checkpoint folder `dir` names: the latest checkpoint when `dir` is a run folder (with
/// `checkpoints/latest`; it must be the run's own, not one copied in from another run), else
/// `dir` itself when it holds a checkpoint's files.
pub fn resolve(dir: &Path) -> Result<PathBuf, TrainError> {
    if let Some(latest) = latest(dir)? {
        // A damaged checkpoint is named as such first; only an intact one can be another's.
        crate::run::checksums::verify(&latest)?;
        check_own(&latest, dir)?;
        return Ok(latest);
    }
    if dir.join(ACTOR_FILE).is_file() || dir.join(TRAINER_FILE).is_file() {
        return Ok(dir.to_path_buf());
    }
    if dir.join(CONFIG_FILE).is_file() {
        return Err(TrainError::run_folder(
            dir,
            RunFolderProblem::NoCheckpointYet,
            format!(
                "{} holds a run but no checkpoint yet (it was stopped before its first one)",
                dir.display()
            ),
        ));
    }
    Err(TrainError::run_folder(
        dir,
        RunFolderProblem::NotARunFolder,
        format!(
            "{} is not a run folder or a checkpoint (no {CONFIG_FILE}, no {CHECKPOINTS_DIR}/)",
            dir.display()
        ),
    ))
}

/// The current checkpoint of the run folder `run_dir`, if it has one: the one
/// `checkpoints/latest` names, or where that file is missing or empty, the newest complete one
/// (`newest_complete`).
pub fn latest(run_dir: &Path) -> Result<Option<PathBuf>, TrainError> {
    match named_latest(run_dir)? {
        Some(dir) => Ok(Some(dir)),
        None => Ok(newest_complete(run_dir)),
    }
}

/// The checkpoint `checkpoints/latest` of `run_dir` names; `None` without that file, or when
/// it is empty (as a file being replaced can be after a crash on some file systems).
fn named_latest(run_dir: &Path) -> Result<Option<PathBuf>, TrainError> {
    let pointer = run_dir.join(CHECKPOINTS_DIR).join(LATEST_FILE);
    let name = match std::fs::read(&pointer) {
        Ok(bytes) => String::from_utf8_lossy(&bytes).trim().to_string(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(TrainError::io("read", &pointer, e)),
    };
    if name.is_empty() {
        return Ok(None);
    }
    let valid = name.bytes().all(|b| b.is_ascii_digit());
    let dir = run_dir.join(CHECKPOINTS_DIR).join(&name);
    if !valid || !dir.is_dir() {
        return Err(TrainError::corrupt(
            &pointer,
            format!(
                "{} names checkpoint `{name}`, which is not in {}; the file was damaged or changed \
                 by hand (delete it: `--resume` then goes on from the newest complete checkpoint)",
                pointer.display(),
                run_dir.join(CHECKPOINTS_DIR).display()
            ),
        ));
    }
    Ok(Some(dir))
}

/// The newest checkpoint folder of `run_dir` whose files pass their checksums (see
/// [`crate::run::checksums`]) and which is the run's own ([`foreign_key`]), for a run folder
/// whose `checkpoints/latest` is missing (deleted by hand, or lost with a disk's cache): a
/// folder is renamed into place only once complete, so the newest one that verifies is the
/// run's latest.
pub(crate) fn newest_complete(run_dir: &Path) -> Option<PathBuf> {
    newest_complete_before(run_dir, u64::MAX)
}

/// [`newest_complete`] among the checkpoints of `run_dir` before iteration `before`.
fn newest_complete_before(run_dir: &Path, before: u64) -> Option<PathBuf> {
    checkpoint_folders(run_dir)
        .into_iter()
        .rev()
        .filter(|dir| iteration_of(dir).is_some_and(|i| i < before))
        .find(|dir| {
            crate::run::checksums::verify(dir).is_ok() && foreign_key(dir, run_dir).is_none()
        })
}

/// How `checkpoints/latest` of `run_dir` is lost where the folder has checkpoint folders:
/// `Some("missing")` or `Some("empty")`; `None` where it names one (or there are none).
pub(crate) fn lost_latest(run_dir: &Path) -> Option<&'static str> {
    if checkpoint_folders(run_dir).is_empty() {
        return None;
    }
    match std::fs::read(run_dir.join(CHECKPOINTS_DIR).join(LATEST_FILE)) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Some("missing"),
        Ok(bytes) if bytes.iter().all(u8::is_ascii_whitespace) => Some("empty"),
        _ => None,
    }
}

/// The checkpoint folders of `run_dir` (`checkpoints/NNNNNNNN`), oldest first.
fn checkpoint_folders(run_dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(run_dir.join(CHECKPOINTS_DIR)) else {
        return Vec::new();
    };
    let mut dirs: Vec<(u64, PathBuf)> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir() && is_checkpoint_name(p))
        .filter_map(|p| Some((iteration_of(&p)?, p)))
        .collect();
    dirs.sort();
    dirs.into_iter().map(|(_, p)| p).collect()
}

/// The iteration a checkpoint folder of a run folder stands for (its name).
pub fn iteration_of(checkpoint: &Path) -> Option<u64> {
    checkpoint.file_name()?.to_str()?.parse().ok()
}

/// Whether `dir` is named as a run folder's checkpoints are: eight or more digits in a
/// `checkpoints/` folder.
pub(crate) fn is_checkpoint_name(dir: &Path) -> bool {
    let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let parent = dir
        .parent()
        .and_then(|p| p.file_name())
        .and_then(|n| n.to_str());
    name.len() >= 8 && name.bytes().all(|b| b.is_ascii_digit()) && parent == Some(CHECKPOINTS_DIR)
}

/// Writes a checkpoint for `iteration` into the run folder `run_dir` with `write` (which fills
/// the empty folder it is given), then makes it the current one, crash-safely (see the module
/// docs), and removes older checkpoints. On any error, the current checkpoint stays as it was.
pub(crate) fn commit(
    run_dir: &Path,
    iteration: u64,
    write: impl FnOnce(&Path) -> Result<(), TrainError>,
) -> Result<PathBuf, TrainError> {
    let root = run_dir.join(CHECKPOINTS_DIR);
    // Never made again from nothing: a run folder deleted while its run trains stays deleted,
    // rather than coming back as a half folder without its config.
    if !run_dir.join(CONFIG_FILE).is_file() {
        return Err(TrainError::run_folder(
            run_dir,
            RunFolderProblem::Gone,
            format!(
                "the run folder {} (or its {CONFIG_FILE}) was deleted or moved away while the run \
                 trained; nothing more is written there (train the run again, into a new folder \
                 or the same path)",
                run_dir.display()
            ),
        ));
    }
    if !root.is_dir() {
        std::fs::create_dir(&root).map_err(|e| TrainError::io("create", &root, e))?;
    }
    let target = folder_of(run_dir, iteration);
    let name = target
        .file_name()
        .expect("a checkpoint folder")
        .to_string_lossy()
        .into_owned();
    let staging = root.join(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir(&staging).map_err(|e| TrainError::io("create", &staging, e))?;
    // Whether the new folder is in place and `latest` must be switched to it.
    let renamed = write(&staging).and_then(|()| {
        crate::fault::point("checkpoint-written");
        fsync_dir(&staging)?;
        if target.exists() {
            // A checkpoint of the same iteration from an earlier, interrupted attempt (or the
            // current one, rewritten on a stop): replace it only if it is not `latest`.
            if named_latest(run_dir)?.as_deref() == Some(target.as_path()) {
                return Ok(false);
            }
            std::fs::remove_dir_all(&target).map_err(|e| TrainError::io("replace", &target, e))?;
        }
        std::fs::rename(&staging, &target).map_err(|e| TrainError::io("rename", &staging, e))?;
        fsync_dir(&root)?;
        crate::fault::point("checkpoint-renamed");
        Ok(true)
    });
    let _ = std::fs::remove_dir_all(&staging);
    if renamed? {
        switch_to(run_dir, &target)?;
    } else {
        remove_stale(run_dir, &target);
    }
    Ok(target)
}

/// The folder of the checkpoint of `iteration` in the run folder `run_dir`.
pub(crate) fn folder_of(run_dir: &Path, iteration: u64) -> PathBuf {
    run_dir
        .join(CHECKPOINTS_DIR)
        .join(format!("{iteration:08}"))
}

/// Makes the complete checkpoint folder `checkpoint` the current one of `run_dir` (`latest`
/// names it) and removes the checkpoints it makes stale: the second half of [`commit`], also
/// redone by a resume that finishes a run whose end was cut short.
pub(crate) fn switch_to(run_dir: &Path, checkpoint: &Path) -> Result<(), TrainError> {
    point_latest_at(run_dir, checkpoint)?;
    remove_stale(run_dir, checkpoint);
    Ok(())
}

/// Makes `checkpoints/latest` of `run_dir` name the checkpoint folder `checkpoint` (durably).
pub(crate) fn point_latest_at(run_dir: &Path, checkpoint: &Path) -> Result<(), TrainError> {
    let pointer = run_dir.join(CHECKPOINTS_DIR).join(LATEST_FILE);
    let name = checkpoint
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    crate::fault::io_point("latest-write").map_err(|e| TrainError::io("write", &pointer, e))?;
    write_durably(&pointer, format!("{name}\n").as_bytes())
}

/// Removes the checkpoint folders of `run_dir` older than the one before `keep` (the run
/// keeps `keep` and its previous checkpoint) and the leftovers of interrupted writes; a
/// checkpoint newer than `keep` is never removed. Best effort: a leftover costs disk space,
/// never correctness.
pub(crate) fn remove_stale(run_dir: &Path, keep: &Path) {
    let root = run_dir.join(CHECKPOINTS_DIR);
    let Ok(entries) = std::fs::read_dir(&root) else {
        return;
    };
    let kept = iteration_of(keep);
    let previous = checkpoint_folders(run_dir)
        .into_iter()
        .filter(|p| iteration_of(p) < kept)
        .next_back();
    for entry in entries.flatten() {
        let path = entry.path();
        let stale = if is_checkpoint_name(&path) {
            iteration_of(&path) < kept && Some(&path) != previous.as_ref()
        } else {
            entry.file_name().to_string_lossy().starts_with('.')
        };
        if path.is_dir() && path != keep && stale {
            let _ = std::fs::remove_dir_all(&path);
        }
    }
}

/// The newest complete checkpoint of `run_dir` older than `checkpoint` (see
/// [`newest_complete`]): where a resume goes on from when `checkpoint` is corrupt.
pub(crate) fn previous_complete(run_dir: &Path, checkpoint: &Path) -> Option<PathBuf> {
    newest_complete_before(run_dir, iteration_of(checkpoint)?)
}
