//! Per-state cost of the explainers on the actor's shape, 7-256-256-1 (ReLU, ReLU, tanh), with a
//! background of K = 100 rows; and a 500-state route explained with exact on all cores.
//!
//! `cargo bench -p rlshap-shap` (release profile). Benchmark ids name the precision and whether
//! one core (`1core`) or the whole rayon pool (`par`) is used. For figures on a busy machine,
//! `cargo run --release -p rlshap-shap --example timing` reports the minimum over repetitions.
//!
//! Measured on the 2-core VM (AVX-512; matrixmultiply's 128×256×256 sgemm ≈ 137 GFLOP/s), while
//! other work (a training run holding ~70 % of one core) shared it:
//!
//! | what | f32 | f64 |
//! |---|---|---|
//! | exact, 1 core, block 256 (min / criterion mean) | 12.5–13.8 / 15.3 ms | 30.7 / 44.6 ms |
//! | exact, coalitions on 2 threads (second core busy) | 14.8 ms | 32.0 ms |
//! | deep, 1 core (min / criterion mean) | 0.18 / 0.28 ms | 0.34 / 0.38 ms |
//! | kernel, all 126 coalitions / 64 sampled, 1 core | ≈ exact / 12.3 ms | |
//! | route of 500 states, exact, 2 threads over states | 64–67 states/s | 28 states/s |
//!
//! Additivity `|φ0 + Σφ − f(x)|` of exact is ≈ 1e-16 in both precisions (the Shapley
//! combination is in f64 and `v(N) = f(x)`, `v(∅) = φ0` exactly); deep's is ≈ 1e-7 in f32.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_nn::{Activation, Layer, Mlp, Scalar};
use rlshap_shap::{
    BackgroundSet, DeepExplainer, DeepScratch, ExactExplainer, Explainer, KernelExplainer,
};
use std::hint::black_box;
use std::time::Duration;

const M: usize = 7;
const K: usize = 100;

fn actor(seed: u64) -> Mlp<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let widths = [M, 256, 256, 1];
    let layers = (0..3)
        .map(|l| {
            let (i, o) = (widths[l], widths[l + 1]);
            let s = 2.0 / (i as f64).sqrt();
            Layer {
                weight: DMatrix::from_fn(o, i, |_, _| rng.random_range(-s..s)),
                bias: DVector::from_fn(o, |_, _| rng.random_range(-0.1..0.1)),
                activation: if l == 2 {
                    Activation::Tanh
                } else {
                    Activation::Relu
                },
            }
        })
        .collect();
    Mlp { layers }
}

fn rows(seed: u64, n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * M).map(|_| rng.random::<f64>()).collect()
}

fn exact_for<T: Scalar>(c: &mut Criterion, name: &str, net: &Mlp<T>, bg: &BackgroundSet) {
    let x = rows(3, 1);
    let mut g = c.benchmark_group(format!("exact_{name}"));
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    for block in [64, 128, 256, 512] {
        let ex = ExactExplainer::new(net, bg)
            .expect("explainer")
            .with_block_rows(block);
        g.bench_with_input(BenchmarkId::new("1core_block", block), &x, |b, x| {
            b.iter(|| black_box(ex.explain(black_box(x)).expect("explain")))
        });
    }
    let ex = ExactExplainer::new(net, bg)
        .expect("explainer")
        .with_parallel(true);
    g.bench_function("par_coalitions", |b| {
        b.iter(|| black_box(ex.explain(black_box(&x)).expect("explain")))
    });
    g.finish();
}

fn bench_exact(c: &mut Criterion) {
    let net = actor(1);
    let bg = BackgroundSet::new(M, rows(2, K), None).expect("bg");
    exact_for(c, "f32", &net.cast::<f32>(), &bg);
    exact_for(c, "f64", &net, &bg);
}

fn bench_deep(c: &mut Criterion) {
    let net = actor(1);
    let bg = BackgroundSet::new(M, rows(2, K), None).expect("bg");
    let x = rows(3, 1);
    let mut g = c.benchmark_group("deep");
    let d32 = DeepExplainer::new(&net.cast::<f32>(), &bg).expect("deep");
    let mut s32 = DeepScratch::default();
    g.bench_function("f32_1core", |b| {
        b.iter(|| black_box(d32.explain_with(black_box(&x), &mut s32).expect("deep")))
    });
    let d64 = DeepExplainer::new(&net, &bg).expect("deep");
    let mut s64 = DeepScratch::default();
    g.bench_function("f64_1core", |b| {
        b.iter(|| black_box(d64.explain_with(black_box(&x), &mut s64).expect("deep")))
    });
    g.bench_function("f32_1core_alloc", |b| {
        b.iter(|| black_box(d32.explain(black_box(&x)).expect("deep")))
    });
    g.finish();
}

fn bench_kernel(c: &mut Criterion) {
    let net = actor(1).cast::<f32>();
    let bg = BackgroundSet::new(M, rows(2, K), None).expect("bg");
    let x = rows(3, 1);
    let mut g = c.benchmark_group("kernel");
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    for samples in [64, 2062] {
        let k = KernelExplainer::new(&net, &bg, samples).expect("kernel");
        g.bench_with_input(
            BenchmarkId::new("f32_1core_samples", samples),
            &x,
            |b, x| b.iter(|| black_box(k.explain(black_box(x)).expect("kernel"))),
        );
    }
    g.finish();
}

fn bench_route(c: &mut Criterion) {
    let net = actor(1);
    let bg = BackgroundSet::new(M, rows(2, K), None).expect("bg");
    let route = rows(4, 500);
    let mut g = c.benchmark_group("route500_exact");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .throughput(Throughput::Elements(500));
    let e32 = ExactExplainer::new(&net.cast::<f32>(), &bg).expect("explainer");
    g.bench_function("f32_par_states", |b| {
        b.iter(|| black_box(e32.explain_many(black_box(&route), true).expect("route")))
    });
    let e64 = ExactExplainer::new(&net, &bg).expect("explainer");
    g.bench_function("f64_par_states", |b| {
        b.iter(|| black_box(e64.explain_many(black_box(&route), true).expect("route")))
    });
    g.finish();
}

criterion_group!(benches, bench_exact, bench_deep, bench_kernel, bench_route);
criterion_main!(benches);
