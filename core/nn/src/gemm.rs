//! Safe GEMM wrappers (the only `unsafe` in the project): an AVX-512 f32 kernel for the
//! training shapes, and `matrixmultiply` for everything else.
//!
//! All matrices are contiguous row-major slices; `ta`/`tb` say that the stored matrix is the
//! transpose of the operand (`op(A) = Aᵀ`).
//!
//! `sgemm` runs its own AVX-512 kernel (x86-64 CPUs with AVX-512F, built with Rust 1.89+, see
//! `build.rs`) when `n ≥ 16`: register tiles of 8 rows × 32 columns over unpacked operands
//! (`B` is packed only when it is stored transposed), which avoids the per-call packing of
//! both operands that dominates `matrixmultiply` at batch 64. The path taken depends only on
//! the shapes and the CPU, so results are bit-identical from run to run on one machine.

#![allow(unsafe_code)]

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
            // SAFETY: the asserts above guarantee that every element addressed by the
            // dimensions and strides lies inside the slices; C does not alias A or B
            // (a `&mut` slice cannot alias shared ones).
            unsafe {
                $kernel(
                    m,
                    k,
                    n,
                    alpha,
                    a.as_ptr(),
                    rsa,
                    csa,
                    b.as_ptr(),
                    rsb,
                    csb,
                    beta,
                    c.as_mut_ptr(),
                    n as isize,
                    1,
                );
            }
        }
    };
}

gemm_impl!(sgemm, f32, matrixmultiply::sgemm, sgemm_fast);
gemm_impl!(dgemm, f64, matrixmultiply::dgemm, no_fast_path);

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

/// Runs the AVX-512 kernel if the build and the CPU have it and the shape suits it; `false`
/// if the caller has to compute the product itself. The caller has checked the slice lengths.
#[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
#[allow(clippy::too_many_arguments)]
#[inline]
fn sgemm_fast(
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    a: &[f32],
    rsa: isize,
    csa: isize,
    b: &[f32],
    rsb: isize,
    csb: isize,
    beta: f32,
    c: &mut [f32],
) -> bool {
    let vector = n == 1 && (csa == 1 || rsa == 1);
    if (n < 16 && !vector) || !simd_available() {
        return false;
    }
    if vector {
        // SAFETY: AVX-512F is available (detected above); A is a contiguous `[m, k]` or
        // `[k, m]` matrix of `m·k` elements, B a vector of `k` (`rsb = 1` when `n = 1`) and C
        // one of `m` (caller's asserts), so every index the kernel forms is in bounds.
        unsafe {
            avx512::gemv(
                m,
                k,
                alpha,
                a.as_ptr(),
                csa == 1,
                b.as_ptr(),
                beta,
                c.as_mut_ptr(),
            );
        }
        return true;
    }
    // SAFETY: AVX-512F is available (detected above). The strides are those of contiguous
    // row-major `[m, k]` / `[k, m]` (A) and `[k, n]` / `[n, k]` (B) matrices whose slices the
    // caller checked to hold `m·k` and `k·n` elements, and C holds `m·n` elements with row
    // stride `n`, so every address the kernel forms is inside its slice (see `avx512::sgemm`).
    unsafe {
        avx512::sgemm(
            m,
            n,
            k,
            alpha,
            a.as_ptr(),
            rsa as usize,
            csa as usize,
            b.as_ptr(),
            rsb as usize,
            csb as usize,
            beta,
            c.as_mut_ptr(),
            avx512::Epilogue::NONE,
        );
    }
    true
}

/// [`sgemm_bias`] on the AVX-512 kernel, if there is one and the shape suits it (else `false`).
#[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
#[allow(clippy::too_many_arguments)]
#[inline]
fn sgemm_bias_fast(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    bias: &[f32],
    relu: bool,
    c: &mut [f32],
) -> bool {
    if n < 16 || !simd_available() {
        return false;
    }
    // SAFETY: AVX-512F is available (detected above); A `[m, k]`, B `[k, n]` and C `[m, n]` are
    // contiguous row-major with the lengths asserted by the caller, and the bias
    // holds `n` elements (checked by the caller), so every address the kernel forms is inside
    // its slice; `c` is a `&mut` slice and cannot alias the others.
    unsafe {
        avx512::sgemm(
            m,
            n,
            k,
            1.0,
            a.as_ptr(),
            k,
            1,
            b.as_ptr(),
            n,
            1,
            0.0,
            c.as_mut_ptr(),
            avx512::Epilogue {
                bias: bias.as_ptr(),
                relu,
            },
        );
    }
    true
}

/// Adam (and the fused soft target update) on the longest prefix of whole 16-lane vectors of
/// one f32 tensor, with the scalar loop's operations in the same order (no FMA contraction), so
/// the result is bit-identical to it. Returns the number of elements done: 0 without AVX-512.
///
/// Panics if the slices differ in length.
pub(crate) fn adam_f32_prefix(
    c: &crate::scalar::AdamCoefs<f32>,
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    target: Option<(&mut [f32], f32, f32)>,
) -> usize {
    let n = p.len();
    assert!(
        g.len() == n && m.len() == n && v.len() == n,
        "adam: tensor shapes"
    );
    let done = n / 16 * 16;
    #[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
    if done > 0 && simd_available() {
        let (tp, tau, keep) = match target {
            Some((t, tau, keep)) => {
                assert_eq!(t.len(), n, "adam: target shape");
                (t.as_mut_ptr(), tau, keep)
            }
            None => (core::ptr::null_mut(), 0.0, 0.0),
        };
        // SAFETY: AVX-512F is available (detected above); all five slices hold `n ≥ done`
        // elements (asserted above) and the `&mut` ones cannot alias each other or `g`.
        unsafe {
            avx512::adam(
                c,
                done,
                p.as_mut_ptr(),
                g.as_ptr(),
                m.as_mut_ptr(),
                v.as_mut_ptr(),
                tp,
                tau,
                keep,
            );
        }
        return done;
    }
    let _ = (c, target, done);
    0
}

#[cfg(not(all(rlshap_avx512, target_arch = "x86_64")))]
use no_fast_path as sgemm_fast;

#[cfg(not(all(rlshap_avx512, target_arch = "x86_64")))]
use no_fast_bias as sgemm_bias_fast;

#[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
// The AVX-512 intrinsics are newer than the MSRV; build.rs enables this module only on
// toolchains that have them.
#[allow(clippy::incompatible_msrv)]
mod avx512 {
    use core::arch::x86_64::*;

    /// Rows of a register tile.
    const MR: usize = 8;
    /// Columns of a register tile (two vectors of 16).
    const NR: usize = 32;
    /// Depth of one pass over a column panel (a packed panel is `KC × NR` floats).
    const KC: usize = 256;

    /// What is done to `alpha·A·B + beta·C` before it is stored.
    #[derive(Clone, Copy)]
    pub struct Epilogue {
        /// Null, or `[n]` values added to every row.
        pub bias: *const f32,
        /// `max(·, 0)` (NaN → 0, like the scalar ReLU).
        pub relu: bool,
    }

    impl Epilogue {
        pub const NONE: Epilogue = Epilogue {
            bias: core::ptr::null(),
            relu: false,
        };
    }

    /// `C[m×n] = ep(alpha·A·B + beta·C)`, C row-major with row stride `n`; element `(i, l)` of
    /// A is `a[i·rsa + l·csa]`, element `(l, j)` of B is `b[l·rsb + j·csb]`. With `beta = 0`, C
    /// is not read.
    ///
    /// # Safety
    /// AVX-512F must be available; every `a[i·rsa + l·csa]` (`i < m`, `l < k`),
    /// `b[l·rsb + j·csb]` (`l < k`, `j < n`), `c[i·n + j]` (`i < m`, `j < n`) and, unless null,
    /// `ep.bias[j]` (`j < n`) must be in bounds of its allocation, and C must not overlap the
    /// others.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub unsafe fn sgemm(
        m: usize,
        n: usize,
        k: usize,
        alpha: f32,
        a: *const f32,
        rsa: usize,
        csa: usize,
        b: *const f32,
        rsb: usize,
        csb: usize,
        beta: f32,
        c: *mut f32,
        ep: Epilogue,
    ) {
        // Packed column panel `[kc, NR]`, zero-padded beyond `nr`: contiguous, so it stays in
        // L1 while every row tile of C streams past it (unpacked rows of a `[k, 256]` matrix
        // are 1 KiB apart and would map onto a few L1 sets).
        // Rows `[0, kc)` are written before they are read.
        let mut pack_buf = core::mem::MaybeUninit::<[f32; KC * NR]>::uninit();
        let pack = pack_buf.as_mut_ptr().cast::<f32>();
        let mut j0 = 0;
        while j0 < n {
            let nr = NR.min(n - j0);
            let mut k0 = 0;
            loop {
                let kc = KC.min(k - k0);
                let beta_eff = if k0 == 0 { beta } else { 1.0 };
                // A single row tile (e.g. the one-row forward pass of acting) reads full-width
                // rows of B in place: there is no reuse that packing would pay for.
                let direct = csb == 1 && m <= MR && nr == NR;
                if csb == 1 && !direct {
                    let lo = nr.min(16);
                    let m0 = ((1u32 << lo) - 1) as __mmask16;
                    let m1 = ((1u32 << (nr - lo)) - 1) as __mmask16;
                    for l in 0..kc {
                        let src = b.add((k0 + l) * rsb + j0);
                        let dst = pack.add(l * NR);
                        _mm512_storeu_ps(dst, _mm512_maskz_loadu_ps(m0, src));
                        _mm512_storeu_ps(
                            dst.add(16),
                            _mm512_maskz_loadu_ps(m1, src.wrapping_add(16)),
                        );
                    }
                } else if csb != 1 {
                    // B stored transposed (`rsb = 1`): 16 × 16 blocks transposed in registers.
                    for jb in [0, 16] {
                        let mut lb = 0;
                        while lb < kc {
                            if jb + 16 <= nr && lb + 16 <= kc && rsb == 1 {
                                let mut rows = [_mm512_setzero_ps(); 16];
                                for (t, row) in rows.iter_mut().enumerate() {
                                    *row = _mm512_loadu_ps(b.add((j0 + jb + t) * csb + k0 + lb));
                                }
                                let cols = transpose16(&rows);
                                for (cidx, col) in cols.iter().enumerate() {
                                    _mm512_storeu_ps(pack.add((lb + cidx) * NR + jb), *col);
                                }
                            } else {
                                for l in lb..kc.min(lb + 16) {
                                    for jj in jb..jb + 16 {
                                        *pack.add(l * NR + jj) = if jj < nr {
                                            *b.add((k0 + l) * rsb + (j0 + jj) * csb)
                                        } else {
                                            0.0
                                        };
                                    }
                                }
                            }
                            lb += 16;
                        }
                    }
                }
                let (bp, ldb) = if direct {
                    (b.add(k0 * rsb + j0), rsb)
                } else {
                    (pack.cast_const(), NR)
                };
                let last = k0 + kc >= k;
                // The bias joins in the first pass over the depth, the ReLU in the last.
                let bias = if k0 == 0 && !ep.bias.is_null() {
                    ep.bias.add(j0)
                } else {
                    core::ptr::null()
                };
                let relu = ep.relu && last;
                let mut i0 = 0;
                while i0 < m {
                    let mr = MR.min(m - i0);
                    let t = Tile {
                        kc,
                        a: a.wrapping_add(i0 * rsa + k0 * csa),
                        rsa,
                        csa,
                        b: bp,
                        ldb,
                        c: c.add(i0 * n + j0),
                        ldc: n,
                        nr,
                        alpha,
                        beta: beta_eff,
                        bias,
                        relu,
                    };
                    match (mr, nr == NR) {
                        (8, true) => tile::<8, true>(&t),
                        (8, false) => tile::<8, false>(&t),
                        (7, _) => tile::<7, false>(&t),
                        (6, _) => tile::<6, false>(&t),
                        (5, _) => tile::<5, false>(&t),
                        (4, _) => tile::<4, false>(&t),
                        (3, _) => tile::<3, false>(&t),
                        (2, _) => tile::<2, false>(&t),
                        _ => tile::<1, false>(&t),
                    }
                    i0 += MR;
                }
                k0 += kc;
                if last {
                    break;
                }
            }
            j0 += NR;
        }
    }

    /// Adam on elements `[0, n)` (`n` a multiple of 16), and the soft update of `tp` (unless
    /// null): the scalar loop of `train.rs` sixteen lanes at a time, same operations, same
    /// order.
    ///
    /// # Safety
    /// AVX-512F must be available; `p`, `g`, `m`, `v` and (unless null) `tp` must hold `n`
    /// elements each and not overlap.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub unsafe fn adam(
        c: &crate::scalar::AdamCoefs<f32>,
        n: usize,
        p: *mut f32,
        g: *const f32,
        m: *mut f32,
        v: *mut f32,
        tp: *mut f32,
        tau: f32,
        keep: f32,
    ) {
        let b1 = _mm512_set1_ps(c.b1);
        let b2 = _mm512_set1_ps(c.b2);
        let one_b1 = _mm512_set1_ps(c.one_b1);
        let one_b2 = _mm512_set1_ps(c.one_b2);
        let step = _mm512_set1_ps(c.step);
        let inv = _mm512_set1_ps(c.inv_sqrt_bc2);
        let eps = _mm512_set1_ps(c.eps);
        let tiny = _mm512_set1_ps(c.tiny);
        let tau = _mm512_set1_ps(tau);
        let keep = _mm512_set1_ps(keep);
        let zero = _mm512_setzero_ps();
        let abs_mask = _mm512_set1_epi32(0x7fff_ffff);
        let mut i = 0;
        while i < n {
            let gr = _mm512_loadu_ps(g.add(i));
            let mi = _mm512_add_ps(
                _mm512_mul_ps(b1, _mm512_loadu_ps(m.add(i))),
                _mm512_mul_ps(one_b1, gr),
            );
            let vi = _mm512_add_ps(
                _mm512_mul_ps(b2, _mm512_loadu_ps(v.add(i))),
                _mm512_mul_ps(_mm512_mul_ps(one_b2, gr), gr),
            );
            // Flush: |mi| < tiny → 0, vi < tiny → 0 (NaN compares false and is kept).
            let mabs = _mm512_castsi512_ps(_mm512_and_si512(_mm512_castps_si512(mi), abs_mask));
            let mi = _mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_LT_OQ>(mabs, tiny), mi, zero);
            let vi = _mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_LT_OQ>(vi, tiny), vi, zero);
            _mm512_storeu_ps(m.add(i), mi);
            _mm512_storeu_ps(v.add(i), vi);
            let den = _mm512_add_ps(_mm512_mul_ps(_mm512_sqrt_ps(vi), inv), eps);
            let pi = _mm512_sub_ps(
                _mm512_loadu_ps(p.add(i)),
                _mm512_div_ps(_mm512_mul_ps(step, mi), den),
            );
            _mm512_storeu_ps(p.add(i), pi);
            if !tp.is_null() {
                let t = _mm512_add_ps(
                    _mm512_mul_ps(keep, _mm512_loadu_ps(tp.add(i))),
                    _mm512_mul_ps(tau, pi),
                );
                _mm512_storeu_ps(tp.add(i), t);
            }
            i += 16;
        }
    }

    /// The transpose of a 16 × 16 block given as 16 rows: element `c` of row `r` becomes
    /// element `r` of column `c`.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn transpose16(r: &[__m512; 16]) -> [__m512; 16] {
        // Pairs of rows interleaved within 128-bit lanes.
        let mut t = [_mm512_setzero_ps(); 16];
        for i in 0..8 {
            t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
            t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
        }
        // u[4g + j]: rows 4g..4g+4 of columns j, j+4, j+8, j+12 (one per 128-bit lane).
        let mut u = [_mm512_setzero_ps(); 16];
        for g in 0..4 {
            let b = 4 * g;
            u[b] = _mm512_shuffle_ps::<0x44>(t[b], t[b + 2]);
            u[b + 1] = _mm512_shuffle_ps::<0xEE>(t[b], t[b + 2]);
            u[b + 2] = _mm512_shuffle_ps::<0x44>(t[b + 1], t[b + 3]);
            u[b + 3] = _mm512_shuffle_ps::<0xEE>(t[b + 1], t[b + 3]);
        }
        // Gather the four row groups' lanes of each column.
        let mut out = [_mm512_setzero_ps(); 16];
        for j in 0..4 {
            let v1 = _mm512_shuffle_f32x4::<0x88>(u[j], u[4 + j]);
            let v2 = _mm512_shuffle_f32x4::<0xDD>(u[j], u[4 + j]);
            let w1 = _mm512_shuffle_f32x4::<0x88>(u[8 + j], u[12 + j]);
            let w2 = _mm512_shuffle_f32x4::<0xDD>(u[8 + j], u[12 + j]);
            out[j] = _mm512_shuffle_f32x4::<0x88>(v1, w1);
            out[j + 8] = _mm512_shuffle_f32x4::<0xDD>(v1, w1);
            out[j + 4] = _mm512_shuffle_f32x4::<0x88>(v2, w2);
            out[j + 12] = _mm512_shuffle_f32x4::<0xDD>(v2, w2);
        }
        out
    }

    /// `c[m] = alpha·A·b + beta·c` for a vector `b[k]`: with `rows_contiguous`, A is row-major
    /// `[m, k]` (dot products); otherwise A is stored `[k, m]` (`c` accumulates rows of the
    /// stored matrix). With `beta = 0`, `c` is not read.
    ///
    /// # Safety
    /// AVX-512F must be available; `a` must hold `m·k`, `b` `k` and `c` `m` elements, and `c`
    /// must not overlap the others.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub unsafe fn gemv(
        m: usize,
        k: usize,
        alpha: f32,
        a: *const f32,
        rows_contiguous: bool,
        b: *const f32,
        beta: f32,
        c: *mut f32,
    ) {
        let finish = |i: usize, ab: f32| {
            let cv = c.add(i);
            let v = alpha * ab;
            *cv = if beta == 0.0 { v } else { v + beta * *cv };
        };
        if rows_contiguous {
            // Four rows at a time, 16 lanes, then a horizontal sum (fixed order).
            let full = k / 16 * 16;
            let tail = ((1u32 << (k - full)) - 1) as __mmask16;
            let mut i = 0;
            while i < m {
                let rows = 4.min(m - i);
                let mut acc = [_mm512_setzero_ps(); 4];
                let mut l = 0;
                while l < full {
                    let bv = _mm512_loadu_ps(b.add(l));
                    for (r, acc) in acc.iter_mut().enumerate().take(rows) {
                        let av = _mm512_loadu_ps(a.add((i + r) * k + l));
                        *acc = _mm512_fmadd_ps(av, bv, *acc);
                    }
                    l += 16;
                }
                if tail != 0 {
                    let bv = _mm512_maskz_loadu_ps(tail, b.wrapping_add(full));
                    for (r, acc) in acc.iter_mut().enumerate().take(rows) {
                        let av = _mm512_maskz_loadu_ps(tail, a.wrapping_add((i + r) * k + full));
                        *acc = _mm512_fmadd_ps(av, bv, *acc);
                    }
                }
                for (r, acc) in acc.iter().enumerate().take(rows) {
                    finish(i + r, _mm512_reduce_add_ps(*acc));
                }
                i += 4;
            }
        } else {
            // Columns of C in blocks of 64, accumulated over the stored rows.
            let mut i0 = 0;
            while i0 < m {
                let w = 64.min(m - i0);
                let mut masks = [0 as __mmask16; 4];
                for (v, mask) in masks.iter_mut().enumerate() {
                    let lanes = w.saturating_sub(16 * v).min(16);
                    *mask = ((1u32 << lanes) - 1) as __mmask16;
                }
                let mut acc = [_mm512_setzero_ps(); 4];
                for l in 0..k {
                    let bv = _mm512_set1_ps(*b.add(l));
                    let row = a.add(l * m + i0);
                    for v in 0..4 {
                        let av = _mm512_maskz_loadu_ps(masks[v], row.wrapping_add(16 * v));
                        acc[v] = _mm512_fmadd_ps(av, bv, acc[v]);
                    }
                }
                let alpha_v = _mm512_set1_ps(alpha);
                let beta_v = _mm512_set1_ps(beta);
                for v in 0..4 {
                    let cv = c.wrapping_add(i0 + 16 * v);
                    let mut r = _mm512_mul_ps(alpha_v, acc[v]);
                    if beta != 0.0 {
                        r = _mm512_fmadd_ps(beta_v, _mm512_maskz_loadu_ps(masks[v], cv), r);
                    }
                    _mm512_mask_storeu_ps(cv, masks[v], r);
                }
                i0 += 64;
            }
        }
    }

    /// One register tile: rows `[0, R)`, columns `[0, nr)` of C (`nr ≤ NR`), over depth `kc`.
    struct Tile {
        kc: usize,
        a: *const f32,
        rsa: usize,
        csa: usize,
        /// Row `l` of the B panel (`NR` readable floats) starts at `b + l·ldb`.
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        nr: usize,
        alpha: f32,
        beta: f32,
        /// Null, or the `nr` bias values of these columns.
        bias: *const f32,
        relu: bool,
    }

    /// `C_tile = alpha·A_tile·B_panel + beta·C_tile`. `FULL`: all `NR` columns (unmasked loads
    /// and stores); otherwise the columns beyond `nr` are masked off.
    ///
    /// # Safety
    /// As [`sgemm`], for the R rows and `nr` columns of this tile.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn tile<const R: usize, const FULL: bool>(t: &Tile) {
        let (m0, m1): (__mmask16, __mmask16) = if FULL {
            (0xffff, 0xffff)
        } else {
            let lo = t.nr.min(16);
            let hi = t.nr.saturating_sub(16);
            (
                ((1u32 << lo) - 1) as __mmask16,
                ((1u32 << hi) - 1) as __mmask16,
            )
        };
        let mut acc0 = [_mm512_setzero_ps(); R];
        let mut acc1 = [_mm512_setzero_ps(); R];
        for l in 0..t.kc {
            let bl = t.b.wrapping_add(l * t.ldb);
            // The panel is padded to NR columns.
            let (b0, b1) = (_mm512_loadu_ps(bl), _mm512_loadu_ps(bl.add(16)));
            let al = t.a.wrapping_add(l * t.csa);
            for r in 0..R {
                let av = _mm512_set1_ps(*al.add(r * t.rsa));
                acc0[r] = _mm512_fmadd_ps(av, b0, acc0[r]);
                acc1[r] = _mm512_fmadd_ps(av, b1, acc1[r]);
            }
        }
        let alpha = _mm512_set1_ps(t.alpha);
        let beta = _mm512_set1_ps(t.beta);
        let zero = _mm512_setzero_ps();
        let (bias0, bias1) = if t.bias.is_null() {
            (zero, zero)
        } else {
            (
                _mm512_maskz_loadu_ps(m0, t.bias),
                _mm512_maskz_loadu_ps(m1, t.bias.wrapping_add(16)),
            )
        };
        for r in 0..R {
            let cr = t.c.wrapping_add(r * t.ldc);
            let mut v0 = acc0[r];
            let mut v1 = acc1[r];
            if t.alpha != 1.0 {
                v0 = _mm512_mul_ps(alpha, v0);
                v1 = _mm512_mul_ps(alpha, v1);
            }
            if t.beta != 0.0 {
                v0 = _mm512_fmadd_ps(beta, _mm512_maskz_loadu_ps(m0, cr), v0);
                v1 = _mm512_fmadd_ps(beta, _mm512_maskz_loadu_ps(m1, cr.wrapping_add(16)), v1);
            }
            if !t.bias.is_null() {
                v0 = _mm512_add_ps(v0, bias0);
                v1 = _mm512_add_ps(v1, bias1);
            }
            if t.relu {
                // maxps returns its second operand when the first is NaN.
                v0 = _mm512_max_ps(v0, zero);
                v1 = _mm512_max_ps(v1, zero);
            }
            if FULL {
                _mm512_storeu_ps(cr, v0);
                _mm512_storeu_ps(cr.add(16), v1);
            } else {
                _mm512_mask_storeu_ps(cr, m0, v0);
                _mm512_mask_storeu_ps(cr.wrapping_add(16), m1, v1);
            }
        }
    }
}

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
