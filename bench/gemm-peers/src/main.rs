//! f32 GEMM side by side on rlshap's shapes, one thread: `gemm`, `faer`, `matrixmultiply`
//! (default features: no threading) and rlshap-nn's `sgemm` (its own kernels, or with
//! `set_simd_kernels(false)` the matrixmultiply fallback). Row-major C = op(A)·op(B).
//!
//! `cargo run --release` (in bench/gemm-peers). Prints the median GFLOP/s of repeated runs.

use std::hint::black_box;
use std::time::Instant;

struct Shape {
    name: &'static str,
    m: usize,
    n: usize,
    k: usize,
    ta: bool,
    tb: bool,
}

fn median_secs(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn main() {
    let shapes = [
        Shape {
            name: "exact SHAP layer 2: 12800x256x256 NN",
            m: 12800,
            n: 256,
            k: 256,
            ta: false,
            tb: false,
        },
        Shape {
            name: "train forward: 64x256x256 NN",
            m: 64,
            n: 256,
            k: 256,
            ta: false,
            tb: false,
        },
        Shape {
            name: "train input grad: 64x256x256 NT (dY·Wᵀ)",
            m: 64,
            n: 256,
            k: 256,
            ta: false,
            tb: true,
        },
        Shape {
            name: "train weight grad: 256x256x64 TN (Xᵀ·dY)",
            m: 256,
            n: 256,
            k: 64,
            ta: true,
            tb: false,
        },
    ];
    println!(
        "avx512f {}, avx2 {}, fma {}",
        std::is_x86_feature_detected!("avx512f"),
        std::is_x86_feature_detected!("avx2"),
        std::is_x86_feature_detected!("fma")
    );
    for s in &shapes {
        let (m, n, k) = (s.m, s.n, s.k);
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.01)
            .collect();
        let b: Vec<f32> = (0..k * n)
            .map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.01)
            .collect();
        let mut c = vec![0.0f32; m * n];
        let reps = if m * n * k > 100_000_000 { 15 } else { 400 };
        let flop = 2.0 * (m * n * k) as f64;
        // Strides of op(A) [m, k] and op(B) [k, n] over row-major storage.
        let (rsa, csa) = if s.ta {
            (1isize, m as isize)
        } else {
            (k as isize, 1)
        };
        let (rsb, csb) = if s.tb {
            (1isize, k as isize)
        } else {
            (n as isize, 1)
        };
        let mut row = |lib: &str, secs: f64| {
            println!(
                "{:<44} {lib:<34} {:>7.1} GFLOP/s",
                s.name,
                flop / secs / 1e9
            )
        };
        rlshap_nn::gemm::set_simd_kernels(true);
        let t = median_secs(reps, || {
            rlshap_nn::gemm::sgemm(m, n, k, 1.0, &a, s.ta, &b, s.tb, 0.0, &mut c);
            black_box(&c);
        });
        row(
            &format!("rlshap-nn sgemm ({})", rlshap_nn::gemm::kernel_name()),
            t,
        );
        rlshap_nn::gemm::set_simd_kernels(false);
        let t = median_secs(reps, || {
            rlshap_nn::gemm::sgemm(m, n, k, 1.0, &a, s.ta, &b, s.tb, 0.0, &mut c);
            black_box(&c);
        });
        row(
            &format!("rlshap-nn sgemm ({})", rlshap_nn::gemm::kernel_name()),
            t,
        );
        rlshap_nn::gemm::set_simd_kernels(true);
        let t = median_secs(reps, || {
            // SAFETY: the strides describe the vectors' row-major matrices.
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
                );
            }
            black_box(&c);
        });
        row("matrixmultiply 0.3 (no threading)", t);
        let t = median_secs(reps, || {
            // SAFETY: as above; gemm's (m, n, k, dst, dst_cs, dst_rs, ...) order.
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    k,
                    c.as_mut_ptr(),
                    1,
                    n as isize,
                    false,
                    a.as_ptr(),
                    csa,
                    rsa,
                    b.as_ptr(),
                    csb,
                    rsb,
                    0.0f32,
                    1.0f32,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
            black_box(&c);
        });
        row("gemm 0.18 (Parallelism::None)", t);
        let am = faer::MatRef::from_row_major_slice(
            &a,
            if s.ta { k } else { m },
            if s.ta { m } else { k },
        );
        let bm = faer::MatRef::from_row_major_slice(
            &b,
            if s.tb { n } else { k },
            if s.tb { k } else { n },
        );
        let am = if s.ta { am.transpose() } else { am };
        let bm = if s.tb { bm.transpose() } else { bm };
        let t = median_secs(reps, || {
            let mut cm = faer::MatMut::from_row_major_slice_mut(&mut c, m, n);
            faer::linalg::matmul::matmul(
                cm.as_mut(),
                faer::Accum::Replace,
                am,
                bm,
                1.0f32,
                faer::Par::Seq,
            );
            black_box(&c);
        });
        row("faer 0.22 (Par::Seq)", t);
    }
}
