//! Safe wrappers over `matrixmultiply`'s GEMM kernels (the only `unsafe` in the project).
//!
//! All matrices are contiguous row-major slices; `ta`/`tb` say that the stored matrix is the
//! transpose of the operand (`op(A) = Aᵀ`).

#![allow(unsafe_code)]

macro_rules! gemm_impl {
    ($name:ident, $t:ty, $kernel:path) => {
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
            assert!(
                a.len() >= m * k,
                "gemm: A has {} elements, needs {}",
                a.len(),
                m * k
            );
            assert!(
                b.len() >= k * n,
                "gemm: B has {} elements, needs {}",
                b.len(),
                k * n
            );
            assert!(
                c.len() >= m * n,
                "gemm: C has {} elements, needs {}",
                c.len(),
                m * n
            );
            if m == 0 || n == 0 {
                return;
            }
            let (rsa, csa) = if ta { (1, m as isize) } else { (k as isize, 1) };
            let (rsb, csb) = if tb { (1, k as isize) } else { (n as isize, 1) };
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

gemm_impl!(sgemm, f32, matrixmultiply::sgemm);
gemm_impl!(dgemm, f64, matrixmultiply::dgemm);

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
}
