//! The checksums of a checkpoint's files (`checksums.json`): recorded when the checkpoint is
//! written, checked before anything is read from it, so that a file changed on disk (flipped
//! bits, a partial copy, an edit by hand) is an error that names the file, never weights or
//! counters loaded silently.
//!
//! `checksums.json` lists every other file of the checkpoint folder with its size and
//! CRC-32C. It is written last, so a folder without it was never completed, and is refused; so
//! is a file it does not list.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::TrainError;

/// The checksums' file in a checkpoint folder.
pub const CHECKSUMS_FILE: &str = "checksums.json";

/// One file's size and checksum.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileSum {
    /// Size in bytes.
    pub bytes: u64,
    /// CRC-32C of the content, 8 hex digits.
    pub crc32c: String,
}

/// The content of `checksums.json`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checksums {
    /// Each file's size and checksum, by name.
    pub files: BTreeMap<String, FileSum>,
}

fn sum_of(bytes: &[u8]) -> FileSum {
    FileSum {
        bytes: bytes.len() as u64,
        crc32c: format!("{:08x}", crate::run::crc32c::crc32c(bytes)),
    }
}

fn read(path: &Path) -> Result<Vec<u8>, TrainError> {
    std::fs::read(path).map_err(|e| TrainError::io("read", path, e))
}

/// Records the checksums of every file in the checkpoint folder `dir` in a new
/// `checksums.json` (fsynced).
pub fn seal(dir: &Path) -> Result<(), TrainError> {
    let mut files = BTreeMap::new();
    let entries = std::fs::read_dir(dir).map_err(|e| TrainError::io("list", dir, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| TrainError::io("list", dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == CHECKSUMS_FILE || !entry.path().is_file() {
            continue;
        }
        files.insert(name, sum_of(&read(&entry.path())?));
    }
    crate::run::checkpoint::write_json(&dir.join(CHECKSUMS_FILE), &Checksums { files })
}

/// Checks the checkpoint folder `dir` against its `checksums.json`: an error names the first
/// file that is missing, differs or is not listed, or says that `checksums.json` itself is
/// missing (the checkpoint was never completed, or was copied in part).
pub fn verify(dir: &Path) -> Result<(), TrainError> {
    let path = dir.join(CHECKSUMS_FILE);
    if !path.is_file() {
        return Err(TrainError::corrupt(
            &path,
            format!(
                "checkpoint {} is incomplete: it has no {CHECKSUMS_FILE}, which is written last \
                 (the write or a copy of it was cut short); restore the folder from a copy",
                dir.display()
            ),
        ));
    }
    let sums: Checksums = crate::run::checkpoint::read_json(&path)?;
    let entries = std::fs::read_dir(dir).map_err(|e| TrainError::io("list", dir, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| TrainError::io("list", dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name != CHECKSUMS_FILE && !sums.files.contains_key(&name) {
            return Err(TrainError::corrupt(
                &entry.path(),
                format!(
                    "{} is not listed in {CHECKSUMS_FILE}: it was added to the checkpoint after \
                     it was written; remove it",
                    entry.path().display()
                ),
            ));
        }
    }
    for (name, expected) in &sums.files {
        let file = dir.join(name);
        if !file.is_file() {
            return Err(TrainError::corrupt(
                &file,
                format!(
                    "checkpoint file {} is missing (its {CHECKSUMS_FILE} lists it)",
                    file.display()
                ),
            ));
        }
        let found = sum_of(&read(&file)?);
        if found != *expected {
            return Err(TrainError::corrupt(
                &file,
                format!(
                    "checkpoint file {} is corrupt: {} bytes with CRC-32C {}, but {} bytes with \
                     CRC-32C {} were written; restore it from a copy (`--resume` of a run folder \
                     goes on from the run's previous checkpoint, which is kept)",
                    file.display(),
                    found.bytes,
                    found.crc32c,
                    expected.bytes,
                    expected.crc32c
                ),
            ));
        }
    }
    Ok(())
}
