//! Simulator throughput: steps per second on random tracks with a simple proportional
//! speed-tracking policy, one core. Run: `cargo bench -p rlshap-sim --bench sim_steps`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rlshap_sim::{Env, EnvConfig};
use std::hint::black_box;

const STEPS: u64 = 100_000;

fn run(env: &mut Env, steps: u64) -> f64 {
    let mut obs = env.reset();
    let mut total = 0.0;
    for _ in 0..steps {
        // Track the current limit: accelerate below it, brake above.
        let err = obs.raw[2] - obs.raw[0];
        let s = env.step((0.3 * err).clamp(-1.0, 1.0));
        total += s.reward;
        obs = if s.terminated || s.truncated {
            env.reset()
        } else {
            s.obs
        };
    }
    total
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim");
    g.throughput(Throughput::Elements(STEPS));
    g.bench_function("random_tracks_p_controller", |b| {
        let mut env = Env::random(0, EnvConfig::default());
        b.iter(|| black_box(run(&mut env, STEPS)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
