//! Mean and standard deviation over seeds of curves whose x values need not agree.

/// The seeds' values at one x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Env steps (or policy steps).
    pub x: f64,
    /// Mean over the runs (the geometric mean, `10^mean(log10 y)`, in log space).
    pub mean: f64,
    /// Population standard deviation over the runs (`ddof = 0`, as `numpy.std`); of `log10 y`
    /// in log space.
    pub std: f64,
    /// Lower edge of the band: `mean - std` (`10^(m - s)` in log space).
    pub low: f64,
    /// Upper edge of the band: `mean + std` (`10^(m + s)` in log space).
    pub high: f64,
    /// Runs averaged.
    pub n: usize,
}

/// `curve`'s value at `x` by linear interpolation between its neighbouring points; `None`
/// outside its x range. `curve` is in order of x.
pub fn value_at(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let i = curve.partition_point(|p| p.0 < x);
    let after = curve.get(i)?;
    if after.0 == x {
        return Some(after.1);
    }
    let before = curve.get(i.checked_sub(1)?)?;
    let t = (x - before.0) / (after.0 - before.0);
    Some(before.1 + t * (after.1 - before.1))
}

/// The first value of `curve` at or after `x` (the first evaluation once a run has taken `x`
/// steps); `None` when the curve ends before `x`.
pub fn first_at_or_after(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    curve.iter().find(|p| p.0 >= x).map(|p| p.1)
}

/// Mean and std of `values` (`ddof = 0`).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Mean +- std over `curves` (one per seed, each in order of x), on the union of their x values
/// within the range that every curve covers: from the latest first x to the earliest last x,
/// so that every point averages every run (curves end where the shortest run ends). A curve
/// is read at an x it lacks by linear interpolation. Empty curves are left out; non-finite
/// values are dropped first. With `log_space`, `log10 y` is averaged (for losses that span
/// orders of magnitude; values `<= 0` are dropped).
pub fn aggregate(curves: &[Vec<(f64, f64)>], log_space: bool) -> Vec<Band> {
    let curves: Vec<Vec<(f64, f64)>> = curves
        .iter()
        .map(|c| {
            c.iter()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_space || *y > 0.0))
                .map(|&(x, y)| (x, if log_space { y.log10() } else { y }))
                .collect::<Vec<_>>()
        })
        .filter(|c| !c.is_empty())
        .collect();
    let Some(start) = curves.iter().map(|c| c[0].0).reduce(f64::max) else {
        return Vec::new();
    };
    let end = curves
        .iter()
        .map(|c| c[c.len() - 1].0)
        .fold(f64::INFINITY, f64::min);
    let mut xs: Vec<f64> = curves
        .iter()
        .flatten()
        .map(|p| p.0)
        .filter(|x| (start..=end).contains(x))
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    xs.into_iter()
        .map(|x| {
            let values: Vec<f64> = curves
                .iter()
                .map(|c| value_at(c, x).expect("x lies in every curve's range"))
                .collect();
            let (mean, std) = mean_std(&values);
            let (m, low, high) = if log_space {
                (
                    10f64.powf(mean),
                    10f64.powf(mean - std),
                    10f64.powf(mean + std),
                )
            } else {
                (mean, mean - std, mean + std)
            };
            Band {
                x,
                mean: m,
                std,
                low,
                high,
                n: values.len(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_on_the_same_steps_average_pointwise() {
        let a = vec![(0.0, 1.0), (10.0, 3.0), (20.0, 5.0)];
        let b = vec![(0.0, 3.0), (10.0, 7.0), (20.0, 5.0)];
        let bands = aggregate(&[a, b], false);
        let got: Vec<(f64, f64, f64, usize)> =
            bands.iter().map(|b| (b.x, b.mean, b.std, b.n)).collect();
        assert_eq!(
            got,
            vec![(0.0, 2.0, 1.0, 2), (10.0, 5.0, 2.0, 2), (20.0, 5.0, 0.0, 2)]
        );
        assert_eq!((bands[1].low, bands[1].high), (3.0, 7.0));
    }

    #[test]
    fn runs_on_other_steps_are_interpolated_within_the_common_range() {
        // Run a is evaluated at 0, 10, 20, 30; run b at 5, 15 and stops at 25.
        let a = vec![(0.0, 0.0), (10.0, 10.0), (20.0, 20.0), (30.0, 30.0)];
        let b = vec![(5.0, 100.0), (15.0, 200.0), (25.0, 300.0)];
        let bands = aggregate(&[a, b], false);
        let xs: Vec<f64> = bands.iter().map(|b| b.x).collect();
        assert_eq!(xs, vec![5.0, 10.0, 15.0, 20.0, 25.0]);
        // At 10: a = 10, b halfway between 100 and 200 = 150: mean 80, std 70.
        assert_eq!((bands[1].mean, bands[1].std), (80.0, 70.0));
        // At 5: a interpolated to 5, b = 100: mean 52.5, std 47.5.
        assert_eq!((bands[0].mean, bands[0].std), (52.5, 47.5));
        assert!(bands.iter().all(|b| b.n == 2));
    }

    #[test]
    fn three_seeds_give_numpys_std() {
        // numpy.std([1, 2, 4]) = sqrt(14/9) = 1.247219128924647
        let curves: Vec<Vec<(f64, f64)>> =
            [1.0, 2.0, 4.0].iter().map(|&y| vec![(1.0, y)]).collect();
        let b = aggregate(&curves, false)[0];
        assert!((b.mean - 7.0 / 3.0).abs() < 1e-15);
        assert!((b.std - 1.247_219_128_924_647).abs() < 1e-15);
    }

    #[test]
    fn log_space_averages_orders_of_magnitude() {
        let curves = vec![vec![(0.0, 10.0)], vec![(0.0, 1000.0)], vec![(0.0, -1.0)]];
        let b = aggregate(&curves, true)[0];
        // The non-positive run is dropped: the geometric mean of 10 and 1000 is 100, std of
        // (1, 3) in log10 is 1, so the band is 10..1000.
        assert_eq!((b.n, b.std), (2, 1.0));
        assert!((b.mean - 100.0).abs() < 1e-9);
        assert!((b.low - 10.0).abs() < 1e-9 && (b.high - 1000.0).abs() < 1e-9);
    }

    #[test]
    fn empty_and_disjoint_curves_give_nothing() {
        assert!(aggregate(&[], false).is_empty());
        assert!(aggregate(&[vec![]], false).is_empty());
        let a = vec![(0.0, 1.0), (1.0, 1.0)];
        let b = vec![(2.0, 1.0), (3.0, 1.0)];
        assert!(aggregate(&[a, b], false).is_empty());
    }

    #[test]
    fn lookups_interpolate_and_find_the_first_evaluation_after() {
        let c = vec![(0.0, 0.0), (10.0, 100.0), (20.0, 50.0)];
        assert_eq!(value_at(&c, 5.0), Some(50.0));
        assert_eq!(value_at(&c, 20.0), Some(50.0));
        assert_eq!(value_at(&c, 21.0), None);
        assert_eq!(value_at(&c, -1.0), None);
        assert_eq!(first_at_or_after(&c, 10.0), Some(100.0));
        assert_eq!(first_at_or_after(&c, 11.0), Some(50.0));
        assert_eq!(first_at_or_after(&c, 21.0), None);
    }
}
