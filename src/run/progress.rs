//! Per-iteration diagnostics as CSV (`progress.csv` in the run folder).
//!
//! One row per iteration, flushed as it is written, so a crash loses nothing already logged.
//! Empty fields mean "not measured this iteration" (no episode ended, no evaluation, no clip
//! fraction for VPG). Floats are written in Rust's shortest round-trip form, so two runs with
//! the same seed give the same text, timing columns aside.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::error::TrainError;
use crate::train::IterationStats;

/// The CSV header, in column order.
pub const COLUMNS: [&str; 24] = [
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
    "resident_mb",
];

/// Columns that hold timings and memory, which differ between otherwise identical runs.
pub const TIMING_COLUMNS: [&str; 5] = [
    "steps_per_second",
    "rollout_seconds",
    "update_seconds",
    "wall_seconds",
    "resident_mb",
];

/// The columns of a `progress.csv` written before `resident_mb` was added: [`COLUMNS`] but
/// its last. [`CsvLogger::resume`] takes such a file and gives its rows an empty last field.
const COLUMNS_BEFORE_RESIDENT_MB: usize = 23;

/// Writes `progress.csv`: critic's [`COLUMNS`], then a column for each of the update rule's
/// own scalars ([`crate::PolicyUpdate::scalar_names`]).
pub struct CsvLogger {
    out: BufWriter<File>,
    path: std::path::PathBuf,
    /// The rule's scalar names, the columns after critic's own.
    rule_columns: Vec<String>,
}

/// The header of a `progress.csv` whose rule reports `rule_columns`.
fn header(rule_columns: &[String]) -> String {
    let mut header = COLUMNS.join(",");
    for c in rule_columns {
        header.push(',');
        header.push_str(c);
    }
    header
}

/// Why `name` cannot be a column of a rule's own scalar, if it cannot: it must be letters,
/// digits and `_`, and not one of critic's columns or another of the rule's.
pub fn rule_column_problem(name: &str, earlier: &[String]) -> Option<String> {
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        Some(format!(
            "the update rule's scalar name `{name}` must be letters, digits and `_` (it is a \
             progress.csv column and a TensorBoard tag)"
        ))
    } else if COLUMNS.contains(&name) {
        Some(format!(
            "the update rule's scalar name `{name}` is one of critic's own progress.csv \
             columns; give it another name"
        ))
    } else if earlier.iter().any(|e| e == name) {
        Some(format!(
            "the update rule lists the scalar name `{name}` twice"
        ))
    } else {
        None
    }
}

/// A measured value, or an empty field. Non-finite values are never written (a run stops
/// before a non-finite loss is logged; a ratio that overflowed is "not measured").
fn opt(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| x.to_string())
        .unwrap_or_default()
}

fn num(v: f64) -> String {
    opt(Some(v))
}

impl CsvLogger {
    /// Creates `path`, which must not exist, and writes the header: [`COLUMNS`], then
    /// `rule_columns`.
    pub fn create(path: &Path, rule_columns: &[String]) -> Result<Self, TrainError> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| TrainError::io("create", &path, e))?;
        let mut logger = Self {
            out: BufWriter::new(file),
            path: path.to_path_buf(),
            rule_columns: rule_columns.to_vec(),
        };
        logger.line(&header(rule_columns))?;
        Ok(logger)
    }

    /// Opens an existing `progress.csv` to continue a run from the checkpoint of `iteration`:
    /// rows after that iteration are dropped, and so is everything from the first row that is
    /// damaged (cut short by a crash or a full disk mid-write, not UTF-8, with too few or too
    /// many fields, out of order), so that the file agrees with the checkpoint as far as its
    /// good rows go. Returns the logger, the number of rows kept and, when the kept rows end
    /// before `iteration` because of a damaged row, what was wrong with it. The file must have
    /// the columns [`CsvLogger::create`] gives it for `rule_columns`.
    pub fn resume(
        path: &Path,
        iteration: u64,
        rule_columns: &[String],
    ) -> Result<(Self, u64, Option<String>), TrainError> {
        let bytes = match std::fs::read(path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(TrainError::io("read", &path, e)),
        };
        let header = header(rule_columns);
        let columns = COLUMNS.len() + rule_columns.len();
        let mut kept = vec![header.clone()];
        let mut lines = bytes.split_inclusive(|&b| b == b'\n');
        // A file from before the `resident_mb` column: its rows get an empty one.
        let mut missing = "";
        match lines.next().map(String::from_utf8_lossy) {
            None => {}
            Some(first) if first.trim_end() == header => {}
            Some(first)
                if rule_columns.is_empty()
                    && first.trim_end() == COLUMNS[..COLUMNS_BEFORE_RESIDENT_MB].join(",") =>
            {
                missing = ",";
            }
            Some(first) => {
                return Err(TrainError::corrupt(
                    path,
                    format!(
                        "{} has the header `{}`, not `{header}`: it was not written by this \
                         version of critic, or by a run whose update rule reports other scalars",
                        path.display(),
                        first.trim_end()
                    ),
                ));
            }
        }
        let mut damage = None;
        for (n, line) in lines.enumerate() {
            let expected = kept.len() as u64;
            if expected > iteration {
                break;
            }
            let row_number = n + 1;
            let Some(line) = line.strip_suffix(b"\n") else {
                damage = Some(format!("row {row_number} is cut short"));
                break;
            };
            let Ok(row) = std::str::from_utf8(line) else {
                damage = Some(format!("row {row_number} is not UTF-8 text"));
                break;
            };
            let row = format!("{row}{missing}");
            let fields = row.split(',').count();
            if fields != columns {
                damage = Some(format!(
                    "row {row_number} has {fields} fields, not {columns}"
                ));
                break;
            }
            if row.split(',').next().and_then(|f| f.parse::<u64>().ok()) != Some(expected) {
                damage = Some(format!("row {row_number} is not iteration {expected}"));
                break;
            }
            kept.push(row);
        }
        let rows = kept.len() as u64 - 1;
        let mut body = kept.join("\n");
        body.push('\n');
        crate::run::checkpoint::write_durably(path, body.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| TrainError::io("open", &path, e))?;
        Ok((
            Self {
                out: BufWriter::new(file),
                path: path.to_path_buf(),
                rule_columns: rule_columns.to_vec(),
            },
            rows,
            damage,
        ))
    }

    /// Flushes the rows written so far to disk (before a checkpoint claims them).
    pub fn sync(&mut self) -> Result<(), TrainError> {
        self.out
            .flush()
            .and_then(|_| self.out.get_ref().sync_all())
            .map_err(|e| TrainError::io("write", &self.path, e))
    }

    fn line(&mut self, line: &str) -> Result<(), TrainError> {
        writeln!(self.out, "{line}")
            .and_then(|_| self.out.flush())
            .map_err(|e| TrainError::io("write", &self.path, e))
    }

    /// Appends the row of one iteration; `wall_seconds` is the time since the run started.
    pub fn write(&mut self, s: &IterationStats, wall_seconds: f64) -> Result<(), TrainError> {
        self.write_row(&row(s, wall_seconds), s)
    }

    /// Appends a row made by [`row`] of `s`, with the rule's scalars of `s` after it.
    pub fn write_row(&mut self, fields: &[String], s: &IterationStats) -> Result<(), TrainError> {
        let mut line = fields.join(",");
        for name in &self.rule_columns {
            line.push(',');
            let value = s.update.scalars.iter().find(|(n, _)| n == name);
            line.push_str(&opt(value.map(|(_, v)| *v)));
        }
        self.line(&line)
    }
}

/// The fields of one iteration's row, in [`COLUMNS`] order; `wall_seconds` is the time since
/// the run started. Unmeasured and non-finite values are empty fields.
pub fn row(s: &IterationStats, wall_seconds: f64) -> Vec<String> {
    let u = &s.update;
    let e = s.eval.as_ref();
    let fields = [
        s.iteration.to_string(),
        s.env_steps.to_string(),
        s.episodes.to_string(),
        opt(s.episode_return),
        opt(s.episode_length),
        num(u.policy_loss),
        num(u.value_loss_before),
        num(u.value_loss_after),
        opt(s.explained_variance),
        num(u.entropy),
        num(u.approx_kl),
        num(u.ratio_max),
        num(u.ratio_min),
        opt(u.clip_fraction),
        num(u.policy_grad_norm),
        num(u.value_grad_norm),
        opt(e.map(|e| e.mean_return)),
        opt(e.map(|e| e.mean_length)),
        opt(e.map(|e| e.value_error)),
        format!("{:.1}", s.steps_per_second),
        format!("{:.4}", s.rollout_seconds),
        format!("{:.4}", s.update_seconds),
        format!("{wall_seconds:.2}"),
        s.resident_bytes
            .map(|b| format!("{:.1}", crate::memory::mib(b)))
            .unwrap_or_default(),
    ];
    debug_assert_eq!(fields.len(), COLUMNS.len());
    fields.to_vec()
}

/// The measured numbers of a row made by [`row`], by column.
pub fn numbers(fields: &[String]) -> Vec<(&'static str, f64)> {
    COLUMNS
        .iter()
        .zip(fields)
        .filter_map(|(c, f)| f.parse::<f64>().ok().map(|v| (*c, v)))
        .collect()
}

/// The values of one column of a `progress.csv`, as `(env_steps, value)` for the rows where the
/// column is measured.
pub fn read_column(path: &Path, column: &str) -> Result<Vec<(f64, f64)>, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io("read", &path, e))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let find = |name: &str| {
        header.iter().position(|c| *c == name).ok_or_else(|| {
            TrainError::corrupt(path, format!("{} has no column `{name}`", path.display()))
        })
    };
    let (x, y) = (find("env_steps")?, find(column)?);
    Ok(lines
        .filter_map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            let x = fields.get(x)?.parse().ok()?;
            let y = fields.get(y)?.parse().ok()?;
            Some((x, y))
        })
        .collect())
}

/// The rows of a `progress.csv` (header included) without the [`TIMING_COLUMNS`]: what two
/// runs with the same seed, on the same backend and machine, have in common to the byte (a
/// resumed run included).
pub fn comparable_rows(path: &Path) -> Result<Vec<String>, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io("read", &path, e))?;
    let keep: Vec<usize> = COLUMNS
        .iter()
        .enumerate()
        .filter(|(_, c)| !TIMING_COLUMNS.contains(c))
        .map(|(i, _)| i)
        .collect();
    Ok(text
        .lines()
        .map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            keep.iter()
                .filter_map(|&i| fields.get(i).copied())
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_progress_csv_from_before_the_memory_column_resumes_with_it_empty() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(crate::run::PROGRESS_FILE);
        let old_header = COLUMNS[..COLUMNS_BEFORE_RESIDENT_MB].join(",");
        let row = |i: u64| {
            let mut fields = vec![i.to_string(), (i * 100).to_string()];
            fields.resize(COLUMNS_BEFORE_RESIDENT_MB, "1".into());
            fields.join(",")
        };
        let text = format!("{old_header}\n{}\n{}\n{}\n", row(1), row(2), row(3));
        std::fs::write(&path, text).unwrap();
        let (logger, kept, damage) = CsvLogger::resume(&path, 2, &[]).unwrap();
        assert_eq!(damage, None);
        drop(logger);
        assert_eq!(kept, 2);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], COLUMNS.join(","));
        assert_eq!(lines[1], format!("{},", row(1)));
        assert_eq!(lines[2], format!("{},", row(2)));
        assert_eq!(lines.len(), 3);
        assert_eq!(read_column(&path, "resident_mb").unwrap(), vec![]);
    }

    #[test]
    fn a_damaged_row_keeps_the_rows_before_it_and_says_what_was_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(crate::run::PROGRESS_FILE);
        let row = |i: u64| {
            let mut fields = vec![i.to_string(), (i * 100).to_string()];
            fields.resize(COLUMNS.len(), "1".into());
            fields.join(",")
        };
        let good = format!("{}\n{}\n{}\n", COLUMNS.join(","), row(1), row(2));
        let cases: [(Vec<u8>, &str); 4] = [
            // A flipped byte that is not UTF-8 in row 3.
            (
                [good.as_bytes(), &row(3).as_bytes()[..5], &[0xff], b"\n"].concat(),
                "row 3 is not UTF-8 text",
            ),
            // A torn last row.
            (
                [good.as_bytes(), &row(3).as_bytes()[..9]].concat(),
                "row 3 is cut short",
            ),
            // A field lost.
            (
                [
                    good.as_bytes(),
                    row(3).replacen(",1", "", 1).as_bytes(),
                    b"\n",
                ]
                .concat(),
                "row 3 has 23 fields, not 24",
            ),
            // Zeros where the row was.
            (
                [good.as_bytes(), &[0u8; 40], b"\n"].concat(),
                "row 3 has 1 fields, not 24",
            ),
        ];
        for (bytes, why) in cases {
            std::fs::write(&path, &bytes).unwrap();
            let (logger, kept, damage) = CsvLogger::resume(&path, 5, &[]).unwrap();
            drop(logger);
            assert_eq!((kept, damage.as_deref()), (2, Some(why)));
            assert_eq!(std::fs::read_to_string(&path).unwrap(), good);
        }
    }
}
