//! Observation normalisation with a running mean and variance, shared by all envs of a vector.
//!
//! As in the paper (and Gymnasium's `NormalizeObservation`): the statistics are updated with each
//! batch of observations the envs return, before that batch is normalised, and
//! `normalised = clip((o - mean) / sqrt(var + epsilon), -clip, clip)`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::EnvError;

/// Running mean and (population) variance of vectors, merged batch by batch (Chan et al.).
///
/// Starts at mean 0, variance 1 and a tiny count (1e-4), as Gymnasium and Stable-Baselines3 do,
/// so the first batch dominates without a division by zero.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Mean of each element.
    pub mean: Vec<f64>,
    /// Variance of each element.
    pub var: Vec<f64>,
    /// Number of vectors seen (plus the initial 1e-4).
    pub count: f64,
}

impl RunningMeanStd {
    /// Fresh statistics for vectors of `dim` elements.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Number of elements per vector.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch of vectors, given row-major as `rows * dim` values.
    ///
    /// # Panics
    /// If `batch.len()` is not a multiple of `dim`.
    pub fn update(&mut self, batch: &[f64]) {
        let dim = self.dim();
        assert!(
            dim > 0 && batch.len().is_multiple_of(dim),
            "batch is not a whole number of rows"
        );
        let n = (batch.len() / dim) as f64;
        if n == 0.0 {
            return;
        }
        let total = self.count + n;
        for j in 0..dim {
            let column = batch.iter().skip(j).step_by(dim);
            let batch_mean = column.clone().sum::<f64>() / n;
            let batch_var = column.map(|x| (x - batch_mean).powi(2)).sum::<f64>() / n;
            let delta = batch_mean - self.mean[j];
            let m2 =
                self.var[j] * self.count + batch_var * n + delta * delta * self.count * n / total;
            self.mean[j] += delta * n / total;
            self.var[j] = m2 / total;
        }
        self.count = total;
    }
}

/// Normalises observations with [`RunningMeanStd`]; can be frozen for evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// The running statistics.
    pub stats: RunningMeanStd,
    /// Normalised values are clipped to `[-clip, clip]`.
    pub clip: f64,
    /// Added to the variance before the square root.
    pub epsilon: f64,
    /// While frozen, [`ObsNormalizer::update_and_normalize`] leaves the statistics alone.
    pub frozen: bool,
}

impl ObsNormalizer {
    /// A normaliser for observations of `dim` elements, with the paper's clip 10 and epsilon 1e-8.
    pub fn new(dim: usize) -> Self {
        Self {
            stats: RunningMeanStd::new(dim),
            clip: 10.0,
            epsilon: 1e-8,
            frozen: false,
        }
    }

    /// Stops (or restarts) updating the statistics.
    pub fn set_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
    }

    /// Updates the statistics with `batch` (unless frozen), then normalises it in place.
    pub fn update_and_normalize(&mut self, batch: &mut [f64]) {
        if !self.frozen {
            self.stats.update(batch);
        }
        self.normalize(batch);
    }

    /// Normalises `batch` in place with the current statistics, without updating them.
    pub fn normalize(&self, batch: &mut [f64]) {
        let dim = self.stats.dim();
        for row in batch.chunks_mut(dim) {
            for ((x, m), v) in row.iter_mut().zip(&self.stats.mean).zip(&self.stats.var) {
                *x = ((*x - m) / (v + self.epsilon).sqrt()).clamp(-self.clip, self.clip);
            }
        }
    }

    /// Writes the normaliser as JSON.
    ///
    /// JSON has no infinities or NaNs, so every value must be finite: an infinite `clip` (no
    /// clipping) cannot be saved, and gives an [`EnvError::Io`] rather than a file that
    /// [`ObsNormalizer::load`] could not read.
    pub fn save(&self, path: &Path) -> Result<(), EnvError> {
        let non_finite = if !self.clip.is_finite() {
            Some("obs_clip")
        } else if !self.epsilon.is_finite() {
            Some("epsilon")
        } else if !self.stats.count.is_finite()
            || !self
                .stats
                .mean
                .iter()
                .chain(&self.stats.var)
                .all(|v| v.is_finite())
        {
            Some("the running statistics")
        } else {
            None
        };
        if let Some(what) = non_finite {
            return Err(EnvError::Io(format!(
                "cannot write {}: {what} must be finite to be saved (JSON has no infinity or NaN)",
                path.display()
            )));
        }
        let text = serde_json::to_string_pretty(self).expect("normaliser serialises");
        crate::write_atomically(path, text.as_bytes())
            .map_err(|e| EnvError::Io(format!("cannot write {}: {e}", path.display())))
    }

    /// Reads a normaliser written by [`ObsNormalizer::save`].
    pub fn load(path: &Path) -> Result<Self, EnvError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| EnvError::Io(format!("cannot read {}: {e}", path.display())))?;
        let n: Self = serde_json::from_str(&text).map_err(|e| {
            EnvError::Io(format!(
                "{} is not a valid normaliser file: {e}",
                path.display()
            ))
        })?;
        let ok = n.stats.mean.len() == n.stats.var.len()
            && n.stats.count > 0.0
            && n.stats.count.is_finite()
            && n.clip.is_finite()
            && n.clip > 0.0
            && n.epsilon.is_finite()
            && n.epsilon >= 0.0
            && n.stats.var.iter().all(|v| v.is_finite() && *v >= 0.0)
            && n.stats.mean.iter().all(|v| v.is_finite());
        if !ok {
            return Err(EnvError::Io(format!(
                "{} holds inconsistent normaliser statistics (lengths differ, or a negative or \
                 non-finite value, or a clip that is not positive)",
                path.display()
            )));
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    #[test]
    fn batch_updates_match_the_statistics_of_all_rows() {
        let rows: Vec<f64> = (0..40)
            .map(|i| ((i * 7919) % 13) as f64 * 0.5 - 2.0)
            .collect();
        let mut rms = RunningMeanStd::new(2);
        rms.update(&rows[..10]);
        rms.update(&rows[10..34]);
        rms.update(&rows[34..]);
        for j in 0..2 {
            let col: Vec<f64> = rows.iter().skip(j).step_by(2).copied().collect();
            let mean = col.iter().sum::<f64>() / col.len() as f64;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / col.len() as f64;
            // The 1e-4 prior count shifts the result by about 1e-5 relative.
            assert!(
                (rms.mean[j] - mean).abs() < 1e-4,
                "{} vs {mean}",
                rms.mean[j]
            );
            assert!(
                (rms.var[j] - var).abs() < 1e-3 * var.max(1.0),
                "{} vs {var}",
                rms.var[j]
            );
        }
    }

    /// The statistics of `rows` (of `dim` values) merged with the prior (mean 0, variance 1,
    /// count 1e-4) as one more weighted sample, by two passes over all the rows.
    fn two_pass_with_prior(rows: &[f64], dim: usize) -> (Vec<f64>, Vec<f64>) {
        let n = (rows.len() / dim) as f64;
        let prior = 1e-4;
        let total = n + prior;
        (0..dim)
            .map(|j| {
                let col = || rows.iter().skip(j).step_by(dim);
                let mean = col().sum::<f64>() / n;
                let var = col().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
                // Merge with the prior: mean 0, variance 1, weight 1e-4.
                let merged_mean = mean * n / total;
                let merged_var = (prior + var * n + mean * mean * prior * n / total) / total;
                (merged_mean, merged_var)
            })
            .unzip()
    }

    proptest! {
        /// Updating batch by batch, over any split of the rows into batches, gives the mean
        /// and variance of all the rows (with the prior).
        #[test]
        fn any_split_into_batches_matches_two_pass_statistics(
            (dim, rows, cuts) in (1usize..4).prop_flat_map(|dim| (
                Just(dim),
                proptest::collection::vec(-1e3f64..1e3, dim..dim * 60),
                proptest::collection::vec(0usize..60, 0..6),
            ))
        ) {
            let rows = &rows[..rows.len() / dim * dim];
            let n_rows = rows.len() / dim;
            let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c % (n_rows + 1)).collect();
            cuts.push(0);
            cuts.push(n_rows);
            cuts.sort_unstable();
            let mut rms = RunningMeanStd::new(dim);
            for w in cuts.windows(2) {
                rms.update(&rows[w[0] * dim..w[1] * dim]);
            }
            prop_assert!((rms.count - (n_rows as f64 + 1e-4)).abs() < 1e-9);
            let (mean, var) = two_pass_with_prior(rows, dim);
            let scale = rows.iter().fold(1.0f64, |m, x| m.max(x.abs()));
            for j in 0..dim {
                prop_assert!(
                    (rms.mean[j] - mean[j]).abs() <= 1e-10 * scale,
                    "mean {}: {} vs {}", j, rms.mean[j], mean[j]
                );
                prop_assert!(
                    (rms.var[j] - var[j]).abs() <= 1e-9 * scale * scale,
                    "var {}: {} vs {}", j, rms.var[j], var[j]
                );
            }
        }
    }

    #[test]
    fn non_finite_values_cannot_be_saved_and_finite_ones_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("obs_norm.json");
        let mut n = ObsNormalizer::new(2);
        n.update_and_normalize(&mut [1.0, 2.0, 3.0, 5.0]);
        n.save(&path).unwrap();
        assert_eq!(ObsNormalizer::load(&path).unwrap(), n);

        let mut unclipped = n.clone();
        unclipped.clip = f64::INFINITY;
        let err = unclipped.save(&dir.path().join("inf.json")).unwrap_err();
        assert!(
            matches!(&err, EnvError::Io(m) if m.contains("obs_clip must be finite to be saved")),
            "{err}"
        );
        assert!(!dir.path().join("inf.json").exists());
        let mut nan = n.clone();
        nan.stats.var[1] = f64::NAN;
        assert!(nan.save(&dir.path().join("nan.json")).is_err());

        // A file with a null clip (as an older build wrote an infinite one) does not load.
        let text = std::fs::read_to_string(&path).unwrap();
        let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
        value["clip"] = serde_json::Value::Null;
        std::fs::write(&path, value.to_string()).unwrap();
        assert!(ObsNormalizer::load(&path).is_err());
        value["clip"] = serde_json::json!(-1.0);
        std::fs::write(&path, value.to_string()).unwrap();
        assert!(ObsNormalizer::load(&path).is_err());
    }

    #[test]
    fn frozen_normalizer_keeps_its_statistics_and_clips() {
        let mut n = ObsNormalizer::new(1);
        n.update_and_normalize(&mut [1.0, 3.0]);
        n.set_frozen(true);
        let before = n.stats.clone();
        let mut x = [1e9, 2.0];
        n.update_and_normalize(&mut x);
        assert_eq!(n.stats, before);
        assert_eq!(x[0], 10.0);
        assert!(x[1].abs() < 1e-3);
    }
}
