//! The nine matrix products of one full-batch value step (batch 2048, observation 17,
//! `[64, 64]` critic, scalar output; forward, then the weight and input gradients), computed
//! by Burn's flex backend and by `matrixmultiply`'s `sgemm`, in one run on one thread.
//!
//! `cargo bench --bench value_step_matmuls` shows whether a hand-written layer on another
//! single-thread f32 GEMM would make the value step faster: the products are about 60M
//! floating-point operations, most of a value step's work.

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{Criterion, criterion_group, criterion_main};

const B: usize = 2048;
const I: usize = 17;
const H: usize = 64;

fn filled(n: usize, seed: u32) -> Vec<f32> {
    (0..n)
        .map(|k| {
            ((k as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 8) as f32 / 16_777_216.0
                - 0.5
        })
        .collect()
}

/// `c = a * b`, row-major `a: [m, k]` and `b: [k, n]` read through the given strides.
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
    // SAFETY: the slices hold m*k, k*n and m*n values at the strides given.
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

fn bench(c: &mut Criterion) {
    critic::alloc::keep_large_allocations_in_heap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()
        .unwrap();
    let (x, w1, w2, w3, g) = (
        filled(B * I, 1),
        filled(I * H, 2),
        filled(H * H, 3),
        filled(H, 4),
        filled(B, 5),
    );
    let mut group = c.benchmark_group("value_step_matmuls");
    group.sample_size(20);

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
    group.bench_function("flex", |bench| {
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
    group.bench_function("matrixmultiply", |bench| {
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
criterion_main!(benches);
