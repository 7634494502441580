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
    fn from_f64_lossy(x: f64) -> Self;
    fn to_f64(self) -> f64;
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
