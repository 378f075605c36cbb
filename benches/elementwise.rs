//! Elementwise kernels of Burn's flex backend on a `[2048, 64]` tensor: the hidden-layer size
//! of a full-batch step. Shows where a tanh MLP's time goes.
//!
//! `cargo bench --bench elementwise`

use burn::tensor::{Device, Distribution, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let device = Device::flex();
    let x = Tensor::<2>::random([2048, 64], Distribution::Uniform(-3.0, 3.0), &device);
    let w = Tensor::<2>::random([64, 64], Distribution::Uniform(-0.1, 0.1), &device);
    let mut group = c.benchmark_group("elementwise_2048x64");
    group.sample_size(20);
    group.bench_function("tanh", |b| b.iter(|| x.clone().tanh().into_data()));
    group.bench_function("exp", |b| b.iter(|| x.clone().exp().into_data()));
    group.bench_function("mul", |b| b.iter(|| (x.clone() * x.clone()).into_data()));
    group.bench_function("mul_scalar", |b| {
        b.iter(|| x.clone().mul_scalar(2.0).into_data())
    });
    group.bench_function("div", |b| b.iter(|| (x.clone() / x.clone()).into_data()));
    group.bench_function("clamp", |b| {
        b.iter(|| x.clone().clamp(-1.0, 1.0).into_data())
    });
    group.bench_function("matmul_64", |b| {
        b.iter(|| x.clone().matmul(w.clone()).into_data())
    });
    group.bench_function("clamp_min_max", |b| {
        b.iter(|| x.clone().clamp_min(-1.0).clamp_max(1.0).into_data())
    });
    group.bench_function("sigmoid", |b| {
        b.iter(|| burn::tensor::activation::sigmoid(x.clone()).into_data())
    });
    group.bench_function("tanh_via_exp", |b| {
        b.iter(|| {
            x.clone()
                .mul_scalar(2.0)
                .exp()
                .add_scalar(1.0)
                .recip()
                .mul_scalar(-2.0)
                .add_scalar(1.0)
                .into_data()
        })
    });
    group.bench_function("critic::nn::tanh", |b| {
        b.iter(|| critic::flex::tanh::tanh(x.clone()).into_data())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
