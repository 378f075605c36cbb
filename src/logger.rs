//! Per-iteration diagnostics as CSV (`progress.csv` in the run folder).
//!
//! One row per iteration, flushed as it is written, so a crash loses nothing already logged.
//! Empty fields mean "not measured this iteration" (no episode ended, no evaluation, no clip
//! fraction for VPG). Floats are written in Rust's shortest round-trip form, so two runs with
//! the same seed give the same text, timing columns aside.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::trainer::{IterationStats, TrainError};

/// The CSV header, in column order.
pub const COLUMNS: [&str; 23] = [
    "iteration",
    "env_steps",
    "episodes",
    "episode_return",
    "episode_length",
    "policy_loss",
    "value_loss_before",
    "value_loss_after",
    "explained_variance",
    "entropy",
    "approx_kl",
    "ratio_max",
    "ratio_min",
    "clip_fraction",
    "policy_grad_norm",
    "value_grad_norm",
    "eval_return",
    "eval_length",
    "value_error",
    "steps_per_second",
    "rollout_seconds",
    "update_seconds",
    "wall_seconds",
];

/// Columns that hold timings, which differ between otherwise identical runs.
pub const TIMING_COLUMNS: [&str; 4] = [
    "steps_per_second",
    "rollout_seconds",
    "update_seconds",
    "wall_seconds",
];

/// Writes `progress.csv`.
pub struct CsvLogger {
    out: BufWriter<File>,
    path: std::path::PathBuf,
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

impl CsvLogger {
    /// Creates `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, TrainError> {
        let file = File::create(path)
            .map_err(|e| TrainError::Io(format!("cannot create {}: {e}", path.display())))?;
        let mut logger = Self {
            out: BufWriter::new(file),
            path: path.to_path_buf(),
        };
        logger.line(&COLUMNS.join(","))?;
        Ok(logger)
    }

    fn line(&mut self, line: &str) -> Result<(), TrainError> {
        writeln!(self.out, "{line}")
            .and_then(|_| self.out.flush())
            .map_err(|e| TrainError::Io(format!("cannot write {}: {e}", self.path.display())))
    }

    /// Appends the row of one iteration; `wall_seconds` is the time since the run started.
    pub fn write(&mut self, s: &IterationStats, wall_seconds: f64) -> Result<(), TrainError> {
        let u = &s.update;
        let e = s.eval.as_ref();
        let fields = [
            s.iteration.to_string(),
            s.env_steps.to_string(),
            s.episodes.to_string(),
            opt(s.episode_return),
            opt(s.episode_length),
            u.policy_loss.to_string(),
            u.value_loss_before.to_string(),
            u.value_loss_after.to_string(),
            s.explained_variance.to_string(),
            u.entropy.to_string(),
            u.approx_kl.to_string(),
            u.ratio_max.to_string(),
            u.ratio_min.to_string(),
            opt(u.clip_fraction),
            u.policy_grad_norm.to_string(),
            u.value_grad_norm.to_string(),
            opt(e.map(|e| e.mean_return)),
            opt(e.map(|e| e.mean_length)),
            opt(e.map(|e| e.value_error)),
            format!("{:.1}", s.steps_per_second),
            format!("{:.4}", s.rollout_seconds),
            format!("{:.4}", s.update_seconds),
            format!("{wall_seconds:.2}"),
        ];
        debug_assert_eq!(fields.len(), COLUMNS.len());
        self.line(&fields.join(","))
    }
}
