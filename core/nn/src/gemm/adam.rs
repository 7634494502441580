//! The f32 Adam step (and the fused soft target update) on whole 16-lane vectors: the entry
//! point `scalar.rs` calls before its scalar loop finishes the tail.

use super::kernels;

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
    if kernels::adam_avx512(c, done, p, g, m, v, target) {
        done
    } else {
        0
    }
}
