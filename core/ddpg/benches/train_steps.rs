//! Training throughput: environment steps per second with one DDPG update per step at the
//! paper's sizes (actor 7-256-256-1, critic 8-256-256-1, batch 64), one core.
//! Run: `cargo bench -p rlshap-ddpg --bench train_steps`. On CPUs with AVX-512 the update is
//! also timed with the kernels switched off (`update_only_batch64_portable_kernels`, the
//! matrixmultiply path), for the speed-up in one process.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rlshap_ddpg::{Config, Trainer};
use std::hint::black_box;

const STEPS: u64 = 1000;

fn bench(c: &mut Criterion) {
    let mut cfg = Config::default();
    cfg.train.warmup_steps = 1000;
    let mut t = Trainer::new(cfg, 0);
    for _ in 0..2000 {
        t.step_once().expect("finite");
    }
    let mut g = c.benchmark_group("ddpg");
    g.throughput(Throughput::Elements(STEPS));
    g.sample_size(20);
    g.bench_function("env_step_plus_update_batch64", |b| {
        b.iter(|| {
            for _ in 0..STEPS {
                t.step_once().expect("finite");
            }
            black_box(t.step)
        })
    });
    let batch = {
        let mut bt = rlshap_ddpg::replay::Batch::new(64, rlshap_ddpg::OBS_DIM);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
        t.buffer.sample(&mut rng, &mut bt);
        bt
    };
    g.throughput(Throughput::Elements(1));
    g.bench_function("update_only_batch64", |b| {
        b.iter(|| black_box(t.agent.update(&batch)))
    });
    // The same update on the portable path (matrixmultiply, scalar Adam), for the ratio.
    if rlshap_nn::gemm::simd_kernels_active() {
        rlshap_nn::gemm::set_simd_kernels(false);
        g.bench_function("update_only_batch64_portable_kernels", |b| {
            b.iter(|| black_box(t.agent.update(&batch)))
        });
        rlshap_nn::gemm::set_simd_kernels(true);
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
