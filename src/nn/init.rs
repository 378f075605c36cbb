use burn::module::{Module, ModuleMapper, Param, ParamId};
use burn::tensor::Tensor;
use rand::Rng;

/// Gives the parameters of `module` the ids `base`, `base + 1`, ... in visiting order.
///
/// Burn draws parameter ids at random, and they are written into module and optimizer files;
/// fixed ids make two runs with the same seed save byte-identical checkpoints. A parameter
/// the module holds twice (tied weights: one `Param` in two places) keeps one id, so it stays
/// tied.
pub fn with_sequential_ids<M: Module>(module: M, base: u64) -> M {
    /// The next id, and the new id of each parameter seen so far.
    struct Ids(u64, std::collections::HashMap<ParamId, ParamId>);
    impl ModuleMapper for Ids {
        fn map_float<const D: usize>(&mut self, mut param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let next = &mut self.0;
            param.id = *self.1.entry(param.id).or_insert_with(|| {
                *next += 1;
                ParamId::from(*next - 1)
            });
            param
        }
    }
    module.map(&mut Ids(base, Default::default()))
}

/// The first parameter id of actors ([`with_sequential_ids`]).
pub(crate) const ACTOR_PARAM_IDS: u64 = 1 << 32;
/// The first parameter id of critics.
pub(crate) const CRITIC_PARAM_IDS: u64 = 2 << 32;

/// A uniform draw from `[0, 1)` with 53 random bits (value-stable across rand versions).
pub(crate) fn unit<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Standard normal draws by the Box-Muller transform (value-stable across rand versions).
pub(crate) fn standard_normal<R: Rng + ?Sized>(rng: &mut R, n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        // u1 in (0, 1], u2 in [0, 1).
        let u1 = 1.0 - unit(rng);
        let u2 = unit(rng);
        let r = (-2.0 * u1.ln()).sqrt();
        let theta = std::f64::consts::TAU * u2;
        out.push(r * theta.cos());
        out.push(r * theta.sin());
    }
    out.truncate(n);
    out
}

/// A `rows x cols` matrix (row-major) with orthonormal rows or columns, times `gain`, as
/// PyTorch's `nn.init.orthogonal_` makes: QR of a Gaussian matrix, signs fixed by R's diagonal.
pub fn orthogonal<R: Rng + ?Sized>(rows: usize, cols: usize, gain: f64, rng: &mut R) -> Vec<f32> {
    // Orthonormalise the columns of a tall matrix (tall x short) by modified Gram-Schmidt,
    // which gives the same Q as Householder QR with R's diagonal made positive.
    let (tall, short) = if rows >= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    let mut a = standard_normal(rng, tall * short); // column-major: column j at [j * tall..]
    for j in 0..short {
        for k in 0..j {
            let dot: f64 = (0..tall).map(|i| a[j * tall + i] * a[k * tall + i]).sum();
            for i in 0..tall {
                a[j * tall + i] -= dot * a[k * tall + i];
            }
        }
        let norm = (0..tall)
            .map(|i| a[j * tall + i].powi(2))
            .sum::<f64>()
            .sqrt();
        for i in 0..tall {
            a[j * tall + i] /= norm;
        }
    }
    let mut out = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            // Tall case: element (r, c) is column c's entry r; wide case: the transpose.
            let v = if rows >= cols {
                a[c * tall + r]
            } else {
                a[r * tall + c]
            };
            out[r * cols + c] = (v * gain) as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A module that holds one parameter twice (tied), and one of its own.
    #[derive(Module, Debug)]
    struct Tied {
        a: Param<Tensor<1>>,
        b: Param<Tensor<1>>,
        c: Param<Tensor<1>>,
    }

    #[test]
    fn tied_parameters_keep_one_id_and_the_others_count_on() {
        let d = burn::tensor::Device::flex();
        let p = Param::from_tensor(Tensor::<1>::zeros([2], &d));
        let m = Tied {
            a: p.clone(),
            b: p,
            c: Param::from_tensor(Tensor::<1>::ones([2], &d)),
        };
        let m = with_sequential_ids(m, 10);
        assert_eq!(m.a.id, ParamId::from(10u64));
        assert_eq!(
            m.b.id,
            ParamId::from(10u64),
            "the tied parameter stays tied"
        );
        assert_eq!(m.c.id, ParamId::from(11u64));
    }

    fn gram(m: &[f32], rows: usize, cols: usize, by_rows: bool) -> Vec<f64> {
        let n = if by_rows { rows } else { cols };
        let at = |i: usize, k: usize| if by_rows { m[i * cols + k] } else { m[k * cols + i] } as f64;
        let len = if by_rows { cols } else { rows };
        let mut g = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                g[i * n + j] = (0..len).map(|k| at(i, k) * at(j, k)).sum();
            }
        }
        g
    }

    #[test]
    fn orthogonal_matrices_have_orthonormal_columns_or_rows_scaled_by_gain() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (rows, cols, by_rows) in [(17, 64, true), (64, 64, false), (64, 6, false)] {
            let gain = 2.0f64.sqrt();
            let m = orthogonal(rows, cols, gain, &mut rng);
            let n = rows.min(cols);
            let g = gram(&m, rows, cols, by_rows);
            for i in 0..n {
                for j in 0..n {
                    let want = if i == j { gain * gain } else { 0.0 };
                    assert!(
                        (g[i * n + j] - want).abs() < 1e-5,
                        "({rows}x{cols}) g[{i},{j}]"
                    );
                }
            }
        }
    }

    #[test]
    fn normal_draws_have_unit_variance() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let x = standard_normal(&mut rng, 100_000);
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.02,
            "mean {mean} var {var}"
        );
    }
}
