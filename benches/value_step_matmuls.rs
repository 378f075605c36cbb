//! One full-batch value step (batch 2048, observation 17, `[64, 64]` tanh critic, scalar
//! output) as critic takes it, against the same step written by hand, and the step's matrix
//! products alone; all in one run on one thread.
//!
//! `cargo bench --bench value_step_matmuls` reports:
//! - `critic_value_step`: `CriticLearner::value_step`, as training takes it (loss, critic's own
//!   gradient on flex, global-norm clipping, Adam), the step `benches/vpg_update` times;
//! - `handwritten_value_step`: the same work in plain Rust on `f32` slices, with no framework
//!   and no allocation: `matrixmultiply` 0.3's `sgemm` for the products, a branch-free rational
//!   tanh that LLVM vectorises (its slope `1 - y^2` taken in the backward loops), the mean
//!   squared error and its gradient, the bias sums, one global L2 norm and Adam. This is the
//!   kind of kernel the speed issue measured critic against;
//! - `matmuls_flex` and `matmuls_matrixmultiply`: the nine products alone (forward, weight and
//!   input gradients), about 60M floating-point operations.
//!
//! Before the timings it prints this core's measured `f32` FMA peak and what the products take
//! at that rate: no single-thread step can be faster than that line.
//!
//! `matrixmultiply` runs its products on every physical core unless `MATMUL_NUM_THREADS` says
//! otherwise; this bench sets it to 1 before anything starts.

mod common;

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{Criterion, criterion_group};

const B: usize = 2048;
const I: usize = 17;
const H: usize = 64;
/// Floating-point operations of the nine products: forward `B x I x H`, `B x H x H`,
/// `B x H x 1`; backward the weight gradients of all three and the input gradients of the
/// upper two (two operations per multiply-add).
const PRODUCT_FLOPS: usize = 2 * B * (I * H + H * H + H) + 2 * B * (H + H + H * H + H * H + I * H);

fn filled(n: usize, seed: u32) -> Vec<f32> {
    (0..n)
        .map(|k| {
            ((k as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 8) as f32 / 16_777_216.0
                - 0.5
        })
        .collect()
}

/// `c = a * b`, `a: [m, k]` and `b: [k, n]` read through the given strides, `c` row-major.
#[allow(clippy::too_many_arguments)]
fn sgemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    rsa: isize,
    csa: isize,
    b: &[f32],
    rsb: isize,
    csb: isize,
    c: &mut [f32],
) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    // SAFETY: the slices hold m*k, k*n and m*n values at the strides given (checked above
    // for the dense layouts this bench uses).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa,
            csa,
            b.as_ptr(),
            rsb,
            csb,
            0.0,
            c.as_mut_ptr(),
            n as isize,
            1,
        )
    }
}

/// A rational `tanh`: `x P(x^2) / Q(x^2)` on `x` clamped to `[-7.9, 7.9]` (degrees 13 and 6,
/// the form vectorised math libraries use); branch-free, so loops over it vectorise. Checked
/// against `f32::tanh` in [`check_tanh`].
#[inline(always)]
fn tanh_rational(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    #[allow(clippy::excessive_precision)]
    const P: [f32; 7] = [
        -2.760_768_5e-16,
        2.000_187_9e-13,
        -8.604_671_5e-11,
        5.122_297e-8,
        1.485_722_4e-5,
        6.372_619_3e-4,
        4.893_524_6e-3,
    ];
    #[allow(clippy::excessive_precision)]
    const Q: [f32; 4] = [1.198_258_4e-6, 1.185_347_1e-4, 2.268_434_6e-3, 4.893_525e-3];
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = P[0];
    for c in &P[1..] {
        p = p * x2 + c;
    }
    let mut q = Q[0];
    for c in &Q[1..] {
        q = q * x2 + c;
    }
    x * p / q
}

/// The rational tanh is within 1e-6 of `f32::tanh` on `[-12, 12]`.
fn check_tanh() {
    let worst = (-120_000..=120_000)
        .map(|k| k as f32 / 10_000.0)
        .map(|x| (tanh_rational(x) - x.tanh()).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "the rational tanh is off by {worst}");
}

/// Parameters, gradients or Adam moments of the `[I, H, H, 1]` critic, weights row-major
/// `[in, out]`.
#[derive(Clone)]
struct Params([Vec<f32>; 6]);

impl Params {
    fn zeros() -> Self {
        Self([I * H, H, H * H, H, H, 1].map(|n| vec![0.0; n]))
    }

    fn random() -> Self {
        let mut p = Self::zeros();
        for (i, t) in p.0.iter_mut().enumerate() {
            let fan_in = [I, 1, H, 1, H, 1][i] as f32;
            *t = filled(t.len(), 10 + i as u32)
                .into_iter()
                .map(|v| v / fan_in.sqrt())
                .collect();
        }
        p
    }
}

/// Everything a hand-written value step needs, allocated once.
struct HandWritten {
    params: Params,
    grads: Params,
    m: Params,
    v: Params,
    t: i32,
    h1: Vec<f32>,
    h2: Vec<f32>,
    out: Vec<f32>,
    g_out: Vec<f32>,
    g1: Vec<f32>,
    g2: Vec<f32>,
}

impl HandWritten {
    fn new() -> Self {
        Self {
            params: Params::random(),
            grads: Params::zeros(),
            m: Params::zeros(),
            v: Params::zeros(),
            t: 0,
            h1: vec![0.0; B * H],
            h2: vec![0.0; B * H],
            out: vec![0.0; B],
            g_out: vec![0.0; B],
            g1: vec![0.0; B * H],
            g2: vec![0.0; B * H],
        }
    }

    /// One Adam step (lr 3e-4, betas 0.9 and 0.999, eps 1e-8) on `mean((V(x) - r)^2)`, the
    /// gradient clipped to a global L2 norm of 1; returns the loss.
    fn step(&mut self, x: &[f32], r: &[f32]) -> f32 {
        let [w1, b1, w2, b2, w3, b3] = &self.params.0;
        let (bi, hi) = (I as isize, H as isize);
        // Forward: h = tanh(x W + b), twice, then V = h2 w3 + b3.
        sgemm(B, I, H, x, bi, 1, w1, hi, 1, &mut self.h1);
        bias_tanh(&mut self.h1, b1);
        sgemm(B, H, H, &self.h1, hi, 1, w2, hi, 1, &mut self.h2);
        bias_tanh(&mut self.h2, b2);
        sgemm(B, H, 1, &self.h2, hi, 1, w3, 1, 1, &mut self.out);
        let mut loss = 0.0;
        for ((g, v), r) in self.g_out.iter_mut().zip(&self.out).zip(r) {
            let d = v + b3[0] - r;
            loss += d * d;
            *g = 2.0 * d / B as f32;
        }
        // Backward, each layer's slope 1 - h^2 from its output.
        let [gw1, gb1, gw2, gb2, gw3, gb3] = &mut self.grads.0;
        sgemm(H, B, 1, &self.h2, 1, hi, &self.g_out, 1, 1, gw3);
        gb3[0] = self.g_out.iter().sum();
        for (row, (g2, h2)) in self
            .g2
            .chunks_exact_mut(H)
            .zip(self.h2.chunks_exact(H))
            .enumerate()
        {
            let g = self.g_out[row];
            for ((g2, h), w) in g2.iter_mut().zip(h2).zip(w3.iter()) {
                *g2 = g * w * (1.0 - h * h);
            }
        }
        sgemm(H, B, H, &self.h1, 1, hi, &self.g2, hi, 1, gw2);
        column_sums(&self.g2, gb2);
        sgemm(B, H, H, &self.g2, hi, 1, w2, 1, hi, &mut self.g1);
        for (g, h) in self.g1.iter_mut().zip(&self.h1) {
            *g *= 1.0 - h * h;
        }
        sgemm(I, B, H, x, 1, bi, &self.g1, hi, 1, gw1);
        column_sums(&self.g1, gb1);
        // Global-norm clipping, then Adam.
        let norm = self
            .grads
            .0
            .iter()
            .flatten()
            .map(|g| g * g)
            .sum::<f32>()
            .sqrt();
        let scale = if norm > 1.0 { 1.0 / (norm + 1e-6) } else { 1.0 };
        self.t += 1;
        let (lr, beta1, beta2, eps) = (3e-4f32, 0.9f32, 0.999f32, 1e-8f32);
        let c1 = 1.0 - beta1.powi(self.t);
        let c2 = 1.0 - beta2.powi(self.t);
        for (((p, g), m), v) in self
            .params
            .0
            .iter_mut()
            .zip(&self.grads.0)
            .zip(&mut self.m.0)
            .zip(&mut self.v.0)
        {
            for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                let g = g * scale;
                *m = beta1 * *m + (1.0 - beta1) * g;
                *v = beta2 * *v + (1.0 - beta2) * g * g;
                *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
            }
        }
        loss / B as f32
    }
}

/// `z <- tanh(z + b)` over the rows of `z: [B, H]`.
fn bias_tanh(z: &mut [f32], b: &[f32]) {
    for row in z.chunks_exact_mut(H) {
        for (z, b) in row.iter_mut().zip(b) {
            *z = tanh_rational(*z + b);
        }
    }
}

/// `out[j] = sum_i g[i, j]` over the rows of `g: [B, H]`.
fn column_sums(g: &[f32], out: &mut [f32]) {
    out.fill(0.0);
    for row in g.chunks_exact(H) {
        for (o, g) in out.iter_mut().zip(row) {
            *o += g;
        }
    }
}

/// This core's `f32` multiply-add rate in GFLOP/s: the best of many short runs of ten
/// independent chains of 8-wide FMAs (AVX2 and FMA; `None` without them).
fn fma_peak_gflops() -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has the features the kernel is compiled for (checked above).
        return Some(unsafe { fma_peak::run() });
    }
    None
}

#[cfg(target_arch = "x86_64")]
mod fma_peak {
    use std::arch::x86_64::*;
    use std::time::Instant;
    const CHAINS: usize = 10;
    const ITERS: usize = 20_000;

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn run() -> f64 {
        let (b, c) = (_mm256_set1_ps(0.999), _mm256_set1_ps(0.001));
        let mut acc: [__m256; CHAINS] = std::array::from_fn(|i| _mm256_set1_ps(i as f32));
        let mut best = f64::INFINITY;
        for _ in 0..2_000 {
            let start = Instant::now();
            for _ in 0..ITERS {
                for a in acc.iter_mut() {
                    *a = _mm256_fmadd_ps(*a, b, c);
                }
                // Keeps the ten chains in registers and apart; emits no instruction.
                // SAFETY: an empty template that only names the registers.
                unsafe {
                    std::arch::asm!(
                        "/* {0} {1} {2} {3} {4} {5} {6} {7} {8} {9} */",
                        inout(ymm_reg) acc[0], inout(ymm_reg) acc[1], inout(ymm_reg) acc[2],
                        inout(ymm_reg) acc[3], inout(ymm_reg) acc[4], inout(ymm_reg) acc[5],
                        inout(ymm_reg) acc[6], inout(ymm_reg) acc[7], inout(ymm_reg) acc[8],
                        inout(ymm_reg) acc[9], options(nomem, nostack),
                    )
                };
            }
            best = best.min(start.elapsed().as_secs_f64());
        }
        std::hint::black_box(acc);
        (ITERS * CHAINS * 8 * 2) as f64 / best / 1e9
    }
}

fn bench(c: &mut Criterion) {
    critic::flex::alloc::keep_large_allocations_in_heap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()
        .unwrap();
    check_tanh();
    match fma_peak_gflops() {
        Some(peak) => println!(
            "this core's f32 FMA peak: {peak:.1} GFLOP/s; the nine products ({:.1} MFLOP) \
             take at least {:.3} ms at that rate",
            PRODUCT_FLOPS as f64 / 1e6,
            PRODUCT_FLOPS as f64 / peak / 1e6
        ),
        None => println!("no AVX2 and FMA: the FMA peak is not measured"),
    }
    let (x, w1, w2, w3, g) = (
        filled(B * I, 1),
        filled(I * H, 2),
        filled(H * H, 3),
        filled(H, 4),
        filled(B, 5),
    );
    let mut group = c.benchmark_group("value_step_matmuls");
    group.sample_size(20);

    let (mut agent, batch) = common::agent_and_batch(B, I, 6, 0);
    group.bench_function("critic_value_step", |bench| {
        bench.iter(|| {
            let (_, mut learner) = agent.split();
            learner
                .value_step(batch.obs.clone(), batch.returns.clone(), String::new)
                .unwrap()
        })
    });
    let returns: Vec<f32> = filled(B, 6).into_iter().map(|r| 20.0 * r).collect();
    let mut hand = HandWritten::new();
    let first = hand.step(&x, &returns);
    assert!(first.is_finite());
    group.bench_function("handwritten_value_step", |bench| {
        bench.iter(|| hand.step(&x, &returns))
    });
    let last = hand.step(&x, &returns);
    assert!(
        last < first,
        "Adam steps should lower the loss: {first} -> {last}"
    );

    let device = Device::flex();
    let t = |v: &[f32], shape: [usize; 2]| {
        Tensor::<2>::from_data(TensorData::new(v.to_vec(), shape), &device)
    };
    let (tx, tw1, tw2, tw3, tg) = (
        t(&x, [B, I]),
        t(&w1, [I, H]),
        t(&w2, [H, H]),
        t(&w3, [H, 1]),
        t(&g, [B, 1]),
    );
    group.bench_function("matmuls_flex", |bench| {
        bench.iter(|| {
            let h1 = tx.clone().matmul(tw1.clone());
            let h2 = h1.clone().matmul(tw2.clone());
            let out = h2.clone().matmul(tw3.clone());
            let gw3 = h2.transpose().matmul(tg.clone());
            let gh2 = tg.clone().matmul(tw3.clone().transpose());
            let gw2 = h1.transpose().matmul(gh2.clone());
            let gh1 = gh2.matmul(tw2.clone().transpose());
            let gw1 = tx.clone().transpose().matmul(gh1);
            // Read every result back, as the next op of a real step would use it.
            [out, gw3, gw2, gw1].map(|r| critic::tensor::to_f32s(r).len())
        })
    });

    let (mut h1, mut h2, mut out) = (vec![0f32; B * H], vec![0f32; B * H], vec![0f32; B]);
    let (mut gw1, mut gw2, mut gw3) = (vec![0f32; I * H], vec![0f32; H * H], vec![0f32; H]);
    let (mut gh1, mut gh2) = (vec![0f32; B * H], vec![0f32; B * H]);
    let (bi, hi) = (I as isize, H as isize);
    group.bench_function("matmuls_matrixmultiply", |bench| {
        bench.iter(|| {
            sgemm(B, I, H, &x, bi, 1, &w1, hi, 1, &mut h1);
            sgemm(B, H, H, &h1, hi, 1, &w2, hi, 1, &mut h2);
            sgemm(B, H, 1, &h2, hi, 1, &w3, 1, 1, &mut out);
            sgemm(H, B, 1, &h2, 1, hi, &g, 1, 1, &mut gw3);
            sgemm(B, 1, H, &g, 1, 1, &w3, 1, 1, &mut gh2);
            sgemm(H, B, H, &h1, 1, hi, &gh2, hi, 1, &mut gw2);
            sgemm(B, H, H, &gh2, hi, 1, &w2, 1, hi, &mut gh1);
            sgemm(I, B, H, &x, 1, bi, &gh1, hi, 1, &mut gw1);
            [out.len(), gw3.len(), gw2.len(), gw1.len()]
        })
    });
    group.finish();
}

criterion_group!(benches, bench);

fn main() {
    // SAFETY: no other thread exists yet to read the environment.
    unsafe { std::env::set_var("MATMUL_NUM_THREADS", "1") };
    benches();
    Criterion::default().configure_from_args().final_summary();
}
