//! Safe GEMM wrappers: an AVX-512 f32 kernel for the training shapes, and `matrixmultiply` for
//! everything else. The dispatch here is safe code; the only `unsafe` in the project is the
//! audited module [`kernels`] (safe wrappers with their `SAFETY` arguments, and the AVX-512
//! kernels in `kernels/avx512.rs`).
//!
//! All matrices are contiguous row-major slices; `ta`/`tb` say that the stored matrix is the
//! transpose of the operand (`op(A) = Aᵀ`).
//!
//! `sgemm` runs its own AVX-512 kernel (x86-64 CPUs with AVX-512F, built with Rust 1.89+, see
//! `build.rs`) when `n ≥ 16`: register tiles of 8 rows × 32 columns over unpacked operands
//! (`B` is packed only when it is stored transposed), which avoids the per-call packing of
//! both operands that dominates `matrixmultiply` at batch 64. The path taken depends only on
//! the shapes and the CPU, so results are bit-identical from run to run on one machine.

mod adam;
mod kernels;

pub(crate) use adam::adam_f32_prefix;

use std::sync::atomic::{AtomicBool, Ordering};

/// Whether the AVX-512 kernels may be used (where built and supported); see
/// [`set_simd_kernels`].
static SIMD_KERNELS: AtomicBool = AtomicBool::new(true);

/// Allows (default) or forbids the AVX-512 kernels for the whole process; with `false` every
/// product goes to `matrixmultiply` and Adam runs its scalar loop, as before the kernels
/// existed. For benchmarks that compare the two paths in one process.
pub fn set_simd_kernels(on: bool) {
    SIMD_KERNELS.store(on, Ordering::Relaxed);
}

/// `true` if this build and CPU run the AVX-512 kernels and they are not switched off.
pub fn simd_kernels_active() -> bool {
    simd_available()
}

/// The f32 kernel family products take on this CPU and build: `"avx512"`, or
/// `"matrixmultiply"` (its AVX2+FMA kernel on x86-64-v3 CPUs; also when the AVX-512 kernels
/// are switched off with [`set_simd_kernels`]).
pub fn kernel_name() -> &'static str {
    if simd_available() {
        "avx512"
    } else {
        "matrixmultiply"
    }
}

#[inline]
fn simd_available() -> bool {
    #[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
    {
        SIMD_KERNELS.load(Ordering::Relaxed) && std::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(all(rlshap_avx512, target_arch = "x86_64")))]
    {
        let _ = SIMD_KERNELS.load(Ordering::Relaxed);
        false
    }
}

/// Panics unless A, B and C hold `m·k`, `k·n` and `m·n` elements (a programming error).
#[inline]
fn check_lengths(m: usize, n: usize, k: usize, a: usize, b: usize, c: usize) {
    assert!(a >= m * k, "gemm: A has {a} elements, needs {}", m * k);
    assert!(b >= k * n, "gemm: B has {b} elements, needs {}", k * n);
    assert!(c >= m * n, "gemm: C has {c} elements, needs {}", m * n);
}
macro_rules! gemm_impl {
    ($name:ident, $t:ty, $kernel:path, $fast:path) => {
        /// `C[m×n] = alpha · op(A)[m×k] · op(B)[k×n] + beta · C`, row-major.
        ///
        /// Panics if a slice is shorter than its dimensions (a programming error, never input).
        #[allow(clippy::too_many_arguments)]
        #[inline]
        pub fn $name(
            m: usize,
            n: usize,
            k: usize,
            alpha: $t,
            a: &[$t],
            ta: bool,
            b: &[$t],
            tb: bool,
            beta: $t,
            c: &mut [$t],
        ) {
            check_lengths(m, n, k, a.len(), b.len(), c.len());
            if m == 0 || n == 0 {
                return;
            }
            let (rsa, csa) = if ta { (1, m as isize) } else { (k as isize, 1) };
            let (rsb, csb) = if tb { (1, k as isize) } else { (n as isize, 1) };
            if $fast(m, n, k, alpha, a, rsa, csa, b, rsb, csb, beta, c) {
                return;
            }
            $kernel(m, n, k, alpha, a, rsa, csa, b, rsb, csb, beta, c);
        }
    };
}

gemm_impl!(sgemm, f32, kernels::portable_sgemm, sgemm_fast);
gemm_impl!(dgemm, f64, kernels::portable_dgemm, no_fast_path);

macro_rules! gemm_bias_impl {
    ($name:ident, $t:ty, $gemm:ident, $fast:path) => {
        /// `C[m×n] = act(A[m×k] · B[k×n] + bias)` with A, B row-major (not transposed), the
        /// bias `[n]` added to every row and `act` ReLU if `relu`, else the identity: a dense
        /// layer's forward pass. C is not read.
        ///
        /// Panics if a slice is shorter than its dimensions (a programming error, never input).
        #[allow(clippy::too_many_arguments)]
        #[inline]
        pub fn $name(
            m: usize,
            n: usize,
            k: usize,
            a: &[$t],
            b: &[$t],
            bias: &[$t],
            relu: bool,
            c: &mut [$t],
        ) {
            assert!(
                bias.len() >= n,
                "gemm: bias has {} elements, needs {n}",
                bias.len()
            );
            check_lengths(m, n, k, a.len(), b.len(), c.len());
            if m == 0 || n == 0 {
                return;
            }
            if !$fast(m, n, k, a, b, bias, relu, c) {
                for r in c.chunks_exact_mut(n).take(m) {
                    r.copy_from_slice(&bias[..n]);
                }
                $gemm(m, n, k, 1.0, a, false, b, false, 1.0, c);
                if relu {
                    for v in c[..m * n].iter_mut() {
                        *v = if *v > 0.0 { *v } else { 0.0 };
                    }
                }
            }
        }
    };
}

gemm_bias_impl!(sgemm_bias, f32, sgemm, sgemm_bias_fast);
gemm_bias_impl!(dgemm_bias, f64, dgemm, no_fast_bias);

/// No special kernel: always `false`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn no_fast_bias<T>(
    _m: usize,
    _n: usize,
    _k: usize,
    _a: &[T],
    _b: &[T],
    _bias: &[T],
    _relu: bool,
    _c: &mut [T],
) -> bool {
    false
}

/// No special kernel: always `false` (the caller falls back to `matrixmultiply`).
#[allow(clippy::too_many_arguments)]
#[inline]
fn no_fast_path<T>(
    _m: usize,
    _n: usize,
    _k: usize,
    _alpha: T,
    _a: &[T],
    _rsa: isize,
    _csa: isize,
    _b: &[T],
    _rsb: isize,
    _csb: isize,
    _beta: T,
    _c: &mut [T],
) -> bool {
    false
}

#[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
use kernels::{sgemm_bias_fast, sgemm_fast};

#[cfg(not(all(rlshap_avx512, target_arch = "x86_64")))]
use no_fast_path as sgemm_fast;

#[cfg(not(all(rlshap_avx512, target_arch = "x86_64")))]
use no_fast_bias as sgemm_bias_fast;

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f64], ta: bool, b: &[f64], tb: bool) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                for l in 0..k {
                    let x = if ta { a[l * m + i] } else { a[i * k + l] };
                    let y = if tb { b[j * k + l] } else { b[l * n + j] };
                    c[i * n + j] += x * y;
                }
            }
        }
        c
    }

    #[test]
    fn all_transpose_combinations_match_naive() {
        let (m, n, k) = (5, 3, 4);
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.11).cos()).collect();
        for ta in [false, true] {
            for tb in [false, true] {
                let mut c = vec![1.0; m * n];
                dgemm(m, n, k, 1.0, &a, ta, &b, tb, 0.0, &mut c);
                let want = naive(m, n, k, &a, ta, &b, tb);
                for (x, y) in c.iter().zip(&want) {
                    assert!((x - y).abs() < 1e-12);
                }
                let af: Vec<f32> = a.iter().map(|&x| x as f32).collect();
                let bf: Vec<f32> = b.iter().map(|&x| x as f32).collect();
                let mut cf = vec![0.0f32; m * n];
                sgemm(m, n, k, 1.0, &af, ta, &bf, tb, 0.0, &mut cf);
                for (x, y) in cf.iter().zip(&want) {
                    assert!((*x as f64 - y).abs() < 1e-5);
                }
            }
        }
    }

    #[test]
    fn gemm_bias_matches_naive() {
        for (m, n, k) in [(1, 16, 7), (9, 47, 8), (64, 256, 300), (5, 3, 4)] {
            let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
            let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.11).cos()).collect();
            let bias: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
            let ab = naive(m, n, k, &a, false, &b, false);
            let af: Vec<f32> = a.iter().map(|&x| x as f32).collect();
            let bf: Vec<f32> = b.iter().map(|&x| x as f32).collect();
            let biasf: Vec<f32> = bias.iter().map(|&x| x as f32).collect();
            for relu in [false, true] {
                let want: Vec<f64> = ab
                    .iter()
                    .enumerate()
                    .map(|(i, v)| {
                        let z = v + bias[i % n];
                        if relu {
                            z.max(0.0)
                        } else {
                            z
                        }
                    })
                    .collect();
                let mut c = vec![f32::NAN; m * n];
                sgemm_bias(m, n, k, &af, &bf, &biasf, relu, &mut c);
                let mut cd = vec![f64::NAN; m * n];
                dgemm_bias(m, n, k, &a, &b, &bias, relu, &mut cd);
                for i in 0..m * n {
                    assert!((c[i] as f64 - want[i]).abs() < 1e-4, "{m}x{n}x{k} {i}");
                    assert!((cd[i] - want[i]).abs() < 1e-12);
                }
            }
        }
    }

    /// The f32 kernel's tiles, masked edges, transposed-B packing and depth blocking (shapes
    /// around the tile sizes 8 × 32 and depth 256), against an f64 reference.
    #[test]
    fn sgemm_matches_naive_on_tile_edges() {
        let shapes = [
            (1, 16, 1),
            (7, 17, 3),
            (8, 32, 256),
            (9, 33, 257),
            (64, 256, 7),
            (17, 47, 300),
            (128, 64, 520),
            (3, 100, 0),
            (64, 1, 256),
            (130, 1, 37),
            (7, 1, 5),
            (256, 1, 64),
            (20, 64, 48),
            (5, 40, 35),
        ];
        for (m, n, k) in shapes {
            let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
            let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.11).cos()).collect();
            let af: Vec<f32> = a.iter().map(|&x| x as f32).collect();
            let bf: Vec<f32> = b.iter().map(|&x| x as f32).collect();
            let c0: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.7).sin()).collect();
            for ta in [false, true] {
                for tb in [false, true] {
                    let ab = naive(m, n, k, &a, ta, &b, tb);
                    for (alpha, beta) in [(1.0f32, 0.0f32), (1.0, 1.0), (-0.5, 0.25)] {
                        let mut c = c0.clone();
                        if beta == 0.0 {
                            c.iter_mut().for_each(|x| *x = f32::NAN);
                        }
                        sgemm(m, n, k, alpha, &af, ta, &bf, tb, beta, &mut c);
                        for (i, x) in c.iter().enumerate() {
                            let want = alpha as f64 * ab[i] + beta as f64 * c0[i] as f64;
                            let tol = 1e-5 * (1.0 + k as f64).sqrt() * 4.0;
                            assert!(
                                (*x as f64 - want).abs() < tol,
                                "m={m} n={n} k={k} ta={ta} tb={tb} alpha={alpha} beta={beta} \
                                 i={i}: {x} vs {want}"
                            );
                        }
                    }
                }
            }
        }
    }
}
