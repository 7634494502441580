//! GFLOP/s of the f32 GEMM at the training shapes (batch 64, 256-wide layers), this crate's
//! `sgemm` against plain `matrixmultiply` (its kernels switched off with
//! `gemm::set_simd_kernels(false)`), min over repetitions (one thread).
//!
//! `cargo run --release -p rlshap-nn --example gemm_speed`

use std::time::Instant;

fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        for _ in 0..20 {
            f();
        }
        best = best.min(t.elapsed().as_secs_f64() / 20.0);
    }
    best
}

fn main() {
    let shapes = [
        ("fwd   64x256x256", 64, 256, 256, false, false),
        ("fwd  128x256x256", 128, 256, 256, false, false),
        ("dW   256x256x64 ", 256, 256, 64, true, false),
        ("dX   128x256x256", 128, 256, 256, false, true),
        ("fwd1  64x256x8  ", 64, 256, 8, false, false),
    ];
    for (name, m, n, k, ta, tb) in shapes {
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut c = vec![0.0f32; m * n];
        let flop = 2.0 * (m * n * k) as f64;
        let mut run = |simd: bool| {
            // The crate's switch: off, every product goes to plain matrixmultiply.
            rlshap_nn::gemm::set_simd_kernels(simd);
            time(200, || {
                rlshap_nn::gemm::sgemm(m, n, k, 1.0, &a, ta, &b, tb, 0.0, &mut c);
                std::hint::black_box(&mut c);
            })
        };
        let t_new = run(true);
        let t_old = run(false);
        println!(
            "{name}: sgemm {:6.1} GFLOP/s ({:5.1} us), matrixmultiply {:6.1} GFLOP/s ({:5.1} us)",
            flop / t_new * 1e-9,
            t_new * 1e6,
            flop / t_old * 1e-9,
            t_old * 1e6
        );
    }
}
