//! DeepSHAP for dense networks: the DeepLIFT rescale rule averaged over the background, as
//! shap's `DeepExplainer` (TensorFlow backend) computes it.
//!
//! For every background row `b` the explained state `x` and `b` are run side by side. Going
//! backward from the output, a linear layer passes the multipliers through its weights, and an
//! element-wise nonlinearity `a = g(z)` (ReLU, and tanh — shap's `Tanh` handler is the same
//! `nonlinearity_1d` rule as `Relu`) multiplies them by
//!
//! * `(g(z_x) − g(z_b)) / (z_x − z_b)` where `|z_x − z_b| ≥ 1e-6`,
//! * the ordinary gradient `g'(z_b)` where `|z_x − z_b| < 1e-6` (shap reads the reference half of
//!   the joint batch, so the gradient is taken at the background row: ReLU `1[a_b > 0]`,
//!   tanh `1 − a_b²`).
//!
//! The output's tanh is treated the same way (the paper explains the action after tanh; shap's
//! graph contains the `Tanh` op and rescales through it), so per background row the
//! attributions sum to `tanh(z_x) − tanh(z_b)` exactly, and
//! `φ_i = Σ_b w_b (x_i − b_i)·m_i(x, b)` sums to `f(x) − E_b f(b)`: additivity holds to rounding
//! (and to the tiny gradient-substitution error where `|Δz| < 1e-6`). shap's mean over the
//! background is the uniform-weight case.

use crate::game::{check_background, check_mlp, check_state};
use crate::{BackgroundSet, Explainer, Explanation, ShapError};
use rayon::prelude::*;
use rlshap_nn::{Activation, Mlp, Scalar};

/// Threshold on `|z_x − z_b|` below which the gradient replaces the finite-difference ratio
/// (shap's `1e-6`).
pub const RESCALE_EPS: f64 = 1e-6;

#[derive(Debug, Clone)]
pub struct DeepExplainer<T: Scalar> {
    net: Mlp<T>,
    bg: BackgroundSet,
    /// Background rows in `T`, `[K, M]`.
    bg_t: Vec<T>,
    /// Per layer: pre-activations `z_l(b)` and activations `a_l(b)` of the background, `[K, n_l]`.
    bg_z: Vec<Vec<T>>,
    bg_a: Vec<Vec<T>>,
    base: f64,
}

/// Reusable buffers for [`DeepExplainer::explain_with`] (a hot loop avoids the allocations).
#[derive(Debug, Clone, Default)]
pub struct DeepScratch<T> {
    zx: Vec<Vec<T>>,
    ax: Vec<Vec<T>>,
    g: Vec<T>,
    g_prev: Vec<T>,
}

impl<T: Scalar> DeepExplainer<T> {
    pub fn new(net: &Mlp<T>, bg: &BackgroundSet) -> Result<Self, ShapError> {
        check_mlp(net)?;
        check_background(bg, net.n_inputs())?;
        let k = bg.len();
        let bg_t: Vec<T> = bg.rows().iter().map(|&v| T::from_f64_lossy(v)).collect();
        let mut bg_z = Vec::with_capacity(net.layers.len());
        let mut bg_a = Vec::with_capacity(net.layers.len());
        let mut cur = bg_t.clone();
        for layer in &net.layers {
            let n = layer.n_out();
            let mut z = vec![T::zero(); k * n];
            for r in z.chunks_exact_mut(n) {
                r.copy_from_slice(layer.bias.as_slice());
            }
            T::gemm(
                k,
                n,
                layer.n_in(),
                T::one(),
                &cur,
                false,
                layer.weight.as_slice(),
                false,
                T::one(),
                &mut z,
            );
            let a: Vec<T> = z.iter().map(|&v| layer.activation.apply(v)).collect();
            bg_z.push(z);
            cur = a.clone();
            bg_a.push(a);
        }
        let base = cur
            .iter()
            .zip(bg.weights())
            .map(|(f, w)| f.to_f64() * w)
            .sum();
        Ok(DeepExplainer {
            net: net.clone(),
            bg: bg.clone(),
            bg_t,
            bg_z,
            bg_a,
            base,
        })
    }

    pub fn background(&self) -> &BackgroundSet {
        &self.bg
    }

    /// [`Explainer::explain`] with caller-owned buffers.
    pub fn explain_with(
        &self,
        x: &[f64],
        s: &mut DeepScratch<T>,
    ) -> Result<Explanation, ShapError> {
        let m = self.net.n_inputs();
        check_state(x, m)?;
        let k = self.bg.len();
        let n_layers = self.net.layers.len();
        s.zx.resize(n_layers, Vec::new());
        s.ax.resize(n_layers, Vec::new());
        // Forward pass of x, keeping every layer's pre-activation and activation.
        let xt: Vec<T> = x.iter().map(|&v| T::from_f64_lossy(v)).collect();
        for (l, layer) in self.net.layers.iter().enumerate() {
            let n = layer.n_out();
            let mut z = std::mem::take(&mut s.zx[l]);
            z.clear();
            z.extend_from_slice(layer.bias.as_slice());
            let input: &[T] = if l == 0 { &xt } else { &s.ax[l - 1] };
            T::gemm(
                1,
                n,
                layer.n_in(),
                T::one(),
                input,
                false,
                layer.weight.as_slice(),
                false,
                T::one(),
                &mut z,
            );
            let mut a = std::mem::take(&mut s.ax[l]);
            a.clear();
            a.extend(z.iter().map(|&v| layer.activation.apply(v)));
            s.zx[l] = z;
            s.ax[l] = a;
        }
        let fx = s.ax[n_layers - 1][0].to_f64();
        // Multipliers of the output w.r.t. the last pre-activation, one per background row.
        let last = n_layers - 1;
        s.g.clear();
        s.g.resize(k, T::one());
        self.rescale_into(last, &s.zx[last], &s.ax[last], &mut s.g);
        // Backward through layers last..1: g_a(l−1) = g_z(l)·W_l, then × rescale of layer l−1.
        for l in (1..n_layers).rev() {
            let layer = &self.net.layers[l];
            let (n_out, n_in) = (layer.n_out(), layer.n_in());
            s.g_prev.clear();
            s.g_prev.resize(k * n_in, T::zero());
            if n_out == 1 {
                // A scalar layer: the product is an outer product.
                let w = layer.weight.as_slice();
                for (gp, &g) in s.g_prev.chunks_exact_mut(n_in).zip(&s.g) {
                    for (o, &wj) in gp.iter_mut().zip(w) {
                        *o = g * wj;
                    }
                }
            } else {
                T::gemm(
                    k,
                    n_in,
                    n_out,
                    T::one(),
                    &s.g,
                    false,
                    layer.weight.as_slice(),
                    true,
                    T::zero(),
                    &mut s.g_prev,
                );
            }
            self.rescale_into(l - 1, &s.zx[l - 1], &s.ax[l - 1], &mut s.g_prev);
            std::mem::swap(&mut s.g, &mut s.g_prev);
        }
        // Input multipliers: g_x = g_z(0)·W_0, `[K, M]`.
        let l0 = &self.net.layers[0];
        s.g_prev.clear();
        s.g_prev.resize(k * m, T::zero());
        T::gemm(
            k,
            m,
            l0.n_out(),
            T::one(),
            &s.g,
            false,
            l0.weight.as_slice(),
            true,
            T::zero(),
            &mut s.g_prev,
        );
        let mut phi = vec![0.0; m];
        for ((gx, b), w) in s
            .g_prev
            .chunks_exact(m)
            .zip(self.bg_t.chunks_exact(m))
            .zip(self.bg.weights())
        {
            for i in 0..m {
                phi[i] += w * ((xt[i] - b[i]) * gx[i]).to_f64();
            }
        }
        Ok(Explanation {
            base_value: self.base,
            fx,
            phi,
        })
    }

    /// `g[k, j] *= multiplier of layer l's activation for (x, b_k)` (g is `[K, n_l]`). Both
    /// candidates are computed and one is selected, so the loops have no branches.
    fn rescale_into(&self, l: usize, zx: &[T], ax: &[T], g: &mut [T]) {
        let n = zx.len();
        let eps = T::from_f64_lossy(RESCALE_EPS);
        let (zero, one) = (T::zero(), T::one());
        let rows = g
            .chunks_exact_mut(n)
            .zip(self.bg_z[l].chunks_exact(n))
            .zip(self.bg_a[l].chunks_exact(n));
        match self.net.layers[l].activation {
            Activation::Identity => {}
            Activation::Relu => {
                for ((gr, zb), ab) in rows {
                    for j in 0..n {
                        let dz = zx[j] - zb[j];
                        let ratio = (ax[j] - ab[j]) / dz;
                        let grad = if ab[j] > zero { one } else { zero };
                        gr[j] *= if dz.abs() < eps { grad } else { ratio };
                    }
                }
            }
            Activation::Tanh => {
                for ((gr, zb), ab) in rows {
                    for j in 0..n {
                        let dz = zx[j] - zb[j];
                        let ratio = (ax[j] - ab[j]) / dz;
                        let grad = one - ab[j] * ab[j];
                        gr[j] *= if dz.abs() < eps { grad } else { ratio };
                    }
                }
            }
        }
    }
}

impl<T: Scalar> Explainer for DeepExplainer<T> {
    fn n_features(&self) -> usize {
        self.net.n_inputs()
    }

    fn base_value(&self) -> f64 {
        self.base
    }

    fn explain(&self, x: &[f64]) -> Result<Explanation, ShapError> {
        self.explain_with(x, &mut DeepScratch::default())
    }

    /// One set of buffers per worker.
    fn explain_many(&self, states: &[f64], parallel: bool) -> Result<Vec<Explanation>, ShapError> {
        let m = self.net.n_inputs();
        crate::check_states_len(states, m)?;
        if parallel {
            states
                .par_chunks_exact(m)
                .map_init(DeepScratch::default, |s, x| self.explain_with(x, s))
                .collect()
        } else {
            let mut s = DeepScratch::default();
            states
                .chunks_exact(m)
                .map(|x| self.explain_with(x, &mut s))
                .collect()
        }
    }
}
