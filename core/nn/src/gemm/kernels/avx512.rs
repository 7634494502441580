//! The AVX-512 kernels themselves (x86-64 with AVX-512F, built on Rust 1.89+, see `build.rs`):
//! the f32 GEMM over register tiles of 8 rows × 32 columns with a fused bias+ReLU epilogue, the
//! GEMV for a vector operand, and the f32 Adam step. Every function is `unsafe` with its
//! contract in a `# Safety` section; the safe wrappers in [`super`] uphold them.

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
                    _mm512_storeu_ps(dst.add(16), _mm512_maskz_loadu_ps(m1, src.wrapping_add(16)));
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
