//! The float types networks run in ([`Scalar`]: f32 and f64) and their GEMM and Adam kernels.

use crate::gemm::{dgemm, dgemm_bias, sgemm, sgemm_bias};

/// The floating-point types networks are computed in: f32 (training, control) and f64
/// (gradient checks, exact SHAP to 1e-10).
pub trait Scalar: nalgebra::RealField + Copy + Default + Send + Sync + 'static {
    /// `C[m×n] = alpha · op(A)[m×k] · op(B)[k×n] + beta · C`, row-major (see [`crate::gemm`]).
    #[allow(clippy::too_many_arguments)]
    fn gemm(
        m: usize,
        n: usize,
        k: usize,
        alpha: Self,
        a: &[Self],
        ta: bool,
        b: &[Self],
        tb: bool,
        beta: Self,
        c: &mut [Self],
    );
    /// `C[m×n] = act(A[m×k] · B[k×n] + bias)`, A and B row-major, `act` ReLU if `relu`
    /// (see [`crate::gemm::sgemm_bias`]).
    #[allow(clippy::too_many_arguments)]
    fn gemm_bias(
        m: usize,
        n: usize,
        k: usize,
        a: &[Self],
        b: &[Self],
        bias: &[Self],
        relu: bool,
        c: &mut [Self],
    );
    /// Adam on a prefix of one tensor with a vector kernel, if there is one for this type and
    /// CPU; returns how many elements it did (the caller does the rest, with the same
    /// arithmetic). See `train.rs`.
    #[doc(hidden)]
    #[inline]
    fn adam_prefix(
        _c: &AdamCoefs<Self>,
        _p: &mut [Self],
        _g: &[Self],
        _m: &mut [Self],
        _v: &mut [Self],
        _target: Option<(&mut [Self], Self, Self)>,
    ) -> usize {
        0
    }
    fn from_f64_lossy(x: f64) -> Self;
    fn to_f64(self) -> f64;
}

/// Per-step constants of an Adam update: `m ← b1·m + one_b1·g`, `v ← b2·v + one_b2·g·g`
/// (moments below `tiny` flushed to zero), `θ ← θ − step·m / (√v·inv_sqrt_bc2 + eps)`.
#[doc(hidden)]
#[derive(Debug, Clone, Copy)]
pub struct AdamCoefs<T> {
    pub step: T,
    pub inv_sqrt_bc2: T,
    pub b1: T,
    pub b2: T,
    pub one_b1: T,
    pub one_b2: T,
    pub eps: T,
    pub tiny: T,
}

impl Scalar for f32 {
    #[inline]
    fn gemm(
        m: usize,
        n: usize,
        k: usize,
        alpha: f32,
        a: &[f32],
        ta: bool,
        b: &[f32],
        tb: bool,
        beta: f32,
        c: &mut [f32],
    ) {
        sgemm(m, n, k, alpha, a, ta, b, tb, beta, c)
    }
    #[inline]
    fn gemm_bias(
        m: usize,
        n: usize,
        k: usize,
        a: &[f32],
        b: &[f32],
        bias: &[f32],
        relu: bool,
        c: &mut [f32],
    ) {
        sgemm_bias(m, n, k, a, b, bias, relu, c)
    }
    #[inline]
    fn adam_prefix(
        c: &AdamCoefs<f32>,
        p: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        target: Option<(&mut [f32], f32, f32)>,
    ) -> usize {
        crate::gemm::adam_f32_prefix(c, p, g, m, v, target)
    }
    #[inline]
    fn from_f64_lossy(x: f64) -> f32 {
        x as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

impl Scalar for f64 {
    #[inline]
    fn gemm(
        m: usize,
        n: usize,
        k: usize,
        alpha: f64,
        a: &[f64],
        ta: bool,
        b: &[f64],
        tb: bool,
        beta: f64,
        c: &mut [f64],
    ) {
        dgemm(m, n, k, alpha, a, ta, b, tb, beta, c)
    }
    #[inline]
    fn gemm_bias(
        m: usize,
        n: usize,
        k: usize,
        a: &[f64],
        b: &[f64],
        bias: &[f64],
        relu: bool,
        c: &mut [f64],
    ) {
        dgemm_bias(m, n, k, a, b, bias, relu, c)
    }
    #[inline]
    fn from_f64_lossy(x: f64) -> f64 {
        x
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
}
