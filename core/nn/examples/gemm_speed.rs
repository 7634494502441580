//! GEMM speed at the DDPG sizes: `cargo run --release -p rlshap-nn --example gemm_speed`.
use rlshap_nn::Scalar;
use std::time::Instant;
fn main() {
    let (b, h) = (64usize, 256usize);
    let x = vec![0.5f32; b * h];
    let w = vec![0.01f32; h * h];
    let mut c = vec![0.0f32; b * h];
    let mut cw = vec![0.0f32; h * h];
    for (name, ta, tb, m, n, k) in [
        ("fwd X·W", false, false, b, h, h),
        ("dX = dZ·Wt", false, true, b, h, h),
        ("dW = Xt·dZ", true, false, h, h, b),
    ] {
        let iters = 2000;
        let t = Instant::now();
        for _ in 0..iters {
            let out: &mut [f32] = if m == h { &mut cw } else { &mut c };
            let a: &[f32] = if ta {
                &x
            } else if m == h {
                &w
            } else {
                &x
            };
            let bb: &[f32] = if ta { &x } else { &w };
            f32::gemm(m, n, k, 1.0, a, ta, bb, tb, 0.0, out);
        }
        let s = t.elapsed().as_secs_f64() / iters as f64;
        println!(
            "{name}: {:.1} us, {:.1} GFLOP/s",
            s * 1e6,
            2.0 * (m * n * k) as f64 / s / 1e9
        );
    }
}
