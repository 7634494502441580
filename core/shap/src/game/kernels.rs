//! Vector kernels of the network game, written so that they vectorize without fast-math.

use rlshap_nn::{Activation, Scalar};

/// `y += a·x` (skipped for `a = 0`).
#[inline]
pub(super) fn axpy<T: Scalar>(a: T, x: &[T], y: &mut [T]) {
    if a != T::zero() {
        for (yj, xj) in y.iter_mut().zip(x) {
            *yj += a * *xj;
        }
    }
}

/// Applies `act` in place, with the match outside the loop so that the loop vectorizes.
pub(crate) fn activate<T: Scalar>(act: Activation, v: &mut [T]) {
    match act {
        Activation::Identity => {}
        Activation::Relu => {
            let zero = T::zero();
            for x in v.iter_mut() {
                *x = if *x > zero { *x } else { zero };
            }
        }
        Activation::Tanh => {
            for x in v.iter_mut() {
                *x = x.tanh();
            }
        }
    }
}

/// `Σ a_j b_j` with eight independent partial sums (vectorizes without fast-math).
#[inline]
pub(crate) fn dot<T: Scalar>(a: &[T], b: &[T]) -> T {
    let mut acc = [T::zero(); 8];
    let n8 = a.len().min(b.len()) / 8 * 8;
    for (ca, cb) in a[..n8].chunks_exact(8).zip(b[..n8].chunks_exact(8)) {
        for j in 0..8 {
            acc[j] += ca[j] * cb[j];
        }
    }
    let mut s = T::zero();
    for (x, y) in a[n8..].iter().zip(&b[n8..]) {
        s += *x * *y;
    }
    acc.iter().fold(s, |t, &v| t + v)
}
