//! The one audited module with `unsafe` code: safe wrappers around `matrixmultiply`'s raw
//! kernels and the AVX-512 kernels of [`avx512`], each with the argument (`SAFETY:`) that its
//! pointers and strides stay inside the slices it was given.

#![allow(unsafe_code)]

use super::check_lengths;
#[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
use super::simd_available;

macro_rules! portable_impl {
    ($name:ident, $t:ty, $kernel:path) => {
        /// `C = alpha·op(A)·op(B) + beta·C` by `matrixmultiply`, for contiguous operands whose
        /// strides `(rsa, csa)`, `(rsb, csb)` are those of row-major `[m, k]` / `[k, m]` and
        /// `[k, n]` / `[n, k]` matrices; C is row-major `[m, n]`.
        ///
        /// Panics if a slice is shorter than its dimensions or a stride is not one of those.
        #[allow(clippy::too_many_arguments)]
        #[inline]
        pub(super) fn $name(
            m: usize,
            n: usize,
            k: usize,
            alpha: $t,
            a: &[$t],
            rsa: isize,
            csa: isize,
            b: &[$t],
            rsb: isize,
            csb: isize,
            beta: $t,
            c: &mut [$t],
        ) {
            check_lengths(m, n, k, a.len(), b.len(), c.len());
            assert!(
                (rsa, csa) == (k as isize, 1) || (rsa, csa) == (1, m as isize),
                "gemm: strides of A"
            );
            assert!(
                (rsb, csb) == (n as isize, 1) || (rsb, csb) == (1, k as isize),
                "gemm: strides of B"
            );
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

portable_impl!(portable_sgemm, f32, matrixmultiply::sgemm);
portable_impl!(portable_dgemm, f64, matrixmultiply::dgemm);

/// Runs the AVX-512 kernel if the build and the CPU have it and the shape suits it; `false`
/// if the caller has to compute the product itself. The caller has checked the slice lengths.
#[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
#[allow(clippy::too_many_arguments)]
#[inline]
pub(super) fn sgemm_fast(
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
pub(super) fn sgemm_bias_fast(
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

/// [`avx512::adam`] on the first `done` elements (a multiple of 16, at most the slices'
/// common length) if the build and the CPU have AVX-512; `false` if the caller has to run the
/// scalar loop.
///
/// Panics if a slice is shorter than `done`.
#[allow(clippy::too_many_arguments)]
pub(super) fn adam_avx512(
    c: &crate::scalar::AdamCoefs<f32>,
    done: usize,
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    target: Option<(&mut [f32], f32, f32)>,
) -> bool {
    #[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
    if done > 0 && simd_available() {
        assert!(
            done % 16 == 0
                && p.len() >= done
                && g.len() >= done
                && m.len() >= done
                && v.len() >= done,
            "adam: tensor shapes"
        );
        let (tp, tau, keep) = match target {
            Some((t, tau, keep)) => {
                assert_eq!(t.len(), p.len(), "adam: target shape");
                (t.as_mut_ptr(), tau, keep)
            }
            None => (core::ptr::null_mut(), 0.0, 0.0),
        };
        // SAFETY: AVX-512F is available (detected above); all five slices hold at least
        // `done` elements (asserted above) and the `&mut` ones cannot alias each other or `g`.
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
        return true;
    }
    let _ = (c, done, p, g, m, v, target);
    false
}

#[cfg(all(rlshap_avx512, target_arch = "x86_64"))]
// The AVX-512 intrinsics are newer than the MSRV; build.rs enables this module only on
// toolchains that have them.
#[allow(clippy::incompatible_msrv)]
mod avx512;
