//! Training support: preallocated batch workspaces, batched backward pass, Adam and soft
//! (Polyak) target updates.
//!
//! Shapes follow [`Layer`]: the raw storage of `weight` (`[out, in]`, column-major) is the
//! row-major `[in, out]` matrix `Wᵀ`. A batch is row-major `[rows, features]`, so a forward
//! pass is `Z = X · Wᵀ + b` and the backward pass is
//! `dWᵀ = Xᵀ · dZ`, `db = Σ_rows dZ`, `dX = dZ · W` — all three are single [`Scalar::gemm`]
//! calls on the stored slices with transpose flags, without copies.

use crate::scalar::AdamCoefs;
use crate::{Activation, Layer, Mlp, Scalar};
use nalgebra::{DMatrix, DVector};
use rand::Rng;

/// Buffers for forward and backward passes of one network on batches of up to `capacity`
/// rows. Nothing is allocated after construction.
#[derive(Debug, Clone)]
pub struct Workspace<T: Scalar> {
    capacity: usize,
    rows: usize,
    /// Copy of the last input batch `[rows, n_in]`.
    input: Vec<T>,
    /// Post-activation output of each layer, `[rows, n_out(l)]`.
    acts: Vec<Vec<T>>,
    /// Gradient w.r.t. each layer's pre-activation, `[rows, n_out(l)]`.
    deltas: Vec<Vec<T>>,
    /// Gradient w.r.t. the network input, `[rows, n_in]`.
    input_grad: Vec<T>,
}

impl<T: Scalar> Workspace<T> {
    /// Buffers for `net` and batches of at most `capacity` rows.
    pub fn new(net: &Mlp<T>, capacity: usize) -> Self {
        Workspace {
            capacity,
            rows: 0,
            input: vec![T::zero(); capacity * net.n_inputs()],
            acts: net
                .layers
                .iter()
                .map(|l| vec![T::zero(); capacity * l.n_out()])
                .collect(),
            deltas: net
                .layers
                .iter()
                .map(|l| vec![T::zero(); capacity * l.n_out()])
                .collect(),
            input_grad: vec![T::zero(); capacity * net.n_inputs()],
        }
    }

    /// Largest batch these buffers hold.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Rows of the last forward pass.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Output `[rows, n_out]` of the last forward pass.
    pub fn output(&self) -> &[T] {
        let a = self.acts.last().map_or(&[][..], |v| v.as_slice());
        let n_out = if self.rows == 0 {
            0
        } else {
            a.len() / self.capacity
        };
        &a[..self.rows * n_out]
    }

    /// Gradient `[rows, n_in]` of the loss w.r.t. the input of the last backward pass (only
    /// filled when that pass was asked for it).
    pub fn input_grad(&self) -> &[T] {
        let n_in = self.input.len() / self.capacity.max(1);
        &self.input_grad[..self.rows * n_in]
    }
}

/// Gradients of all parameters of a network, in the parameters' storage layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Grads<T: Scalar> {
    /// Per layer: gradient of `weight` in its raw storage order (row-major `[in, out]`).
    pub weight: Vec<Vec<T>>,
    /// Per layer: gradient of `bias`.
    pub bias: Vec<Vec<T>>,
}

impl<T: Scalar> Grads<T> {
    /// Zero gradients shaped like `net`.
    pub fn zeros_like(net: &Mlp<T>) -> Self {
        Grads {
            weight: net
                .layers
                .iter()
                .map(|l| vec![T::zero(); l.weight.len()])
                .collect(),
            bias: net
                .layers
                .iter()
                .map(|l| vec![T::zero(); l.bias.len()])
                .collect(),
        }
    }
}

impl<T: Scalar> Mlp<T> {
    /// A new network `sizes[0] → sizes[1] → … → sizes[n]` with `hidden` activation on all but
    /// the last layer and `output` on the last. Weights and biases of hidden layers are drawn
    /// from `U(−1/√in, 1/√in)` (the PyTorch/Lillicrap fan-in initialisation), those of the last
    /// layer from `U(−final_scale, final_scale)` (Lillicrap et al. use 3e-3).
    pub fn init<R: Rng + ?Sized>(
        sizes: &[usize],
        hidden: Activation,
        output: Activation,
        final_scale: f64,
        rng: &mut R,
    ) -> Self {
        let n = sizes.len().saturating_sub(1);
        let layers = (0..n)
            .map(|i| {
                let (n_in, n_out) = (sizes[i], sizes[i + 1]);
                let last = i + 1 == n;
                let s = if last {
                    final_scale
                } else {
                    1.0 / (n_in as f64).sqrt()
                };
                // Row-major [in, out] storage order (= column-major [out, in]).
                let w: Vec<T> = (0..n_in * n_out)
                    .map(|_| T::from_f64_lossy(rng.random_range(-s..=s)))
                    .collect();
                let b: Vec<T> = (0..n_out)
                    .map(|_| T::from_f64_lossy(rng.random_range(-s..=s)))
                    .collect();
                Layer {
                    weight: DMatrix::from_vec(n_out, n_in, w),
                    bias: DVector::from_vec(b),
                    activation: if last { output } else { hidden },
                }
            })
            .collect();
        Mlp { layers }
    }

    /// Number of trainable parameters.
    pub fn n_params(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weight.len() + l.bias.len())
            .sum()
    }

    /// `true` if every weight and bias is finite.
    pub fn is_finite(&self) -> bool {
        self.layers
            .iter()
            .all(|l| l.weight.iter().all(|x| x.is_finite()) && l.bias.iter().all(|x| x.is_finite()))
    }

    /// Forward pass of `rows` inputs (`x` row-major `[rows, n_in]`), keeping the activations
    /// in `ws` for [`Mlp::backward`]; returns the output `[rows, n_out]`.
    ///
    /// Panics if `rows` exceeds the workspace capacity or `x` is too short (programming errors).
    pub fn forward_ws<'w>(&self, ws: &'w mut Workspace<T>, x: &[T], rows: usize) -> &'w [T] {
        assert!(rows <= ws.capacity, "batch larger than workspace");
        let n_in = self.n_inputs();
        ws.rows = rows;
        ws.input[..rows * n_in].copy_from_slice(&x[..rows * n_in]);
        for (i, layer) in self.layers.iter().enumerate() {
            let (before, rest) = ws.acts.split_at_mut(i);
            let src: &[T] = if i == 0 { &ws.input } else { &before[i - 1] };
            layer.forward_into(src, rows, &mut rest[0]);
        }
        ws.output()
    }

    /// Forward pass of a single input without GEMM packing (a row-by-row AXPY over the
    /// stored `Wᵀ`, skipping zero inputs, which ReLU makes common); `ws` must hold at least one
    /// row. Same result as [`Mlp::forward_ws`] up to floating-point summation order. This is
    /// the per-step action of the training loop, where a packed GEMM with one row would cost
    /// as much as the product itself.
    pub fn forward_one<'w>(&self, ws: &'w mut Workspace<T>, x: &[T]) -> &'w [T] {
        assert!(ws.capacity >= 1, "workspace without rows");
        let n_in = self.n_inputs();
        ws.rows = 1;
        ws.input[..n_in].copy_from_slice(&x[..n_in]);
        for (i, layer) in self.layers.iter().enumerate() {
            let (before, rest) = ws.acts.split_at_mut(i);
            let src: &[T] = if i == 0 { &ws.input } else { &before[i - 1] };
            let n_out = layer.n_out();
            let out = &mut rest[0][..n_out];
            out.copy_from_slice(layer.bias.as_slice());
            for (xi, row) in src[..layer.n_in()]
                .iter()
                .zip(layer.weight.as_slice().chunks_exact(n_out))
            {
                if *xi != T::zero() {
                    for (o, w) in out.iter_mut().zip(row) {
                        *o += *xi * *w;
                    }
                }
            }
            match layer.activation {
                Activation::Identity => {}
                Activation::Relu => {
                    for v in out.iter_mut() {
                        *v = if *v > T::zero() { *v } else { T::zero() };
                    }
                }
                Activation::Tanh => {
                    for v in out.iter_mut() {
                        *v = v.tanh();
                    }
                }
            }
        }
        ws.output()
    }

    /// Backward pass after [`Mlp::forward_ws`] on the same workspace. `d_out` is the gradient
    /// of the loss w.r.t. the output, `[rows, n_out]`. With `grads` the parameter gradients are
    /// written (overwritten, not accumulated); with `input_grad` the gradient w.r.t. the input
    /// is left in [`Workspace::input_grad`].
    pub fn backward(
        &self,
        ws: &mut Workspace<T>,
        d_out: &[T],
        grads: Option<&mut Grads<T>>,
        input_grad: bool,
    ) {
        let rows = ws.rows;
        self.backward_partial(ws, d_out, grads.map(|g| (g, rows)), input_grad);
    }

    /// As [`Mlp::backward`], but the parameter gradients are taken over the first
    /// `param_rows` rows only, while deltas (and the input gradient) are propagated for all
    /// rows. This lets one pass over a stacked batch serve two losses: the critic's TD loss on
    /// the first rows (parameter gradients) and the actor's loss on the rest (input gradient).
    pub fn backward_partial(
        &self,
        ws: &mut Workspace<T>,
        d_out: &[T],
        mut grads: Option<(&mut Grads<T>, usize)>,
        input_grad: bool,
    ) {
        let rows = ws.rows;
        let n = self.layers.len();
        if n == 0 {
            return;
        }
        // Delta of the last layer: d_out ⊙ act'(z), with act' from the output.
        {
            let l = &self.layers[n - 1];
            let m = rows * l.n_out();
            let deltas = &mut ws.deltas[n - 1][..m];
            deltas.copy_from_slice(&d_out[..m]);
            mul_act_grad(l.activation, deltas, &ws.acts[n - 1][..m]);
        }
        for i in (0..n).rev() {
            let l = &self.layers[i];
            let (n_in, n_out) = (l.n_in(), l.n_out());
            let x: &[T] = if i == 0 { &ws.input } else { &ws.acts[i - 1] };
            if let Some((g, prow)) = grads.as_mut() {
                let prow = (*prow).min(rows);
                // dWᵀ[in, out] = Xᵀ · dZ over the first `prow` rows.
                T::gemm(
                    n_in,
                    n_out,
                    prow,
                    T::one(),
                    x,
                    true,
                    &ws.deltas[i],
                    false,
                    T::zero(),
                    &mut g.weight[i],
                );
                let gb = &mut g.bias[i];
                gb.iter_mut().for_each(|v| *v = T::zero());
                for r in ws.deltas[i][..prow * n_out].chunks_exact(n_out) {
                    for (b, d) in gb.iter_mut().zip(r) {
                        *b += *d;
                    }
                }
            }
            if i == 0 {
                if input_grad {
                    // dX[rows, in] = dZ · (Wᵀ)ᵀ
                    T::gemm(
                        rows,
                        n_in,
                        n_out,
                        T::one(),
                        &ws.deltas[0],
                        false,
                        l.weight.as_slice(),
                        true,
                        T::zero(),
                        &mut ws.input_grad,
                    );
                }
            } else {
                let (lo, hi) = ws.deltas.split_at_mut(i);
                let dprev = &mut lo[i - 1];
                T::gemm(
                    rows,
                    n_in,
                    n_out,
                    T::one(),
                    &hi[0],
                    false,
                    l.weight.as_slice(),
                    true,
                    T::zero(),
                    dprev,
                );
                let m = rows * n_in;
                mul_act_grad(
                    self.layers[i - 1].activation,
                    &mut dprev[..m],
                    &ws.acts[i - 1][..m],
                );
            }
        }
    }

    /// After a [`Mlp::backward_partial`] on `ws`: column `col` of the gradient w.r.t. the
    /// input for rows `[r0, r0 + out.len())`, written to `out` — the same values as those
    /// columns of [`Workspace::input_grad`] (up to summation order) at a fraction of the cost of
    /// the full input gradient (DDPG needs only `∂Q/∂a` of the actor's rows).
    ///
    /// Panics if the rows exceed those of the last pass or `col` is not an input.
    pub fn input_grad_col(&self, ws: &Workspace<T>, col: usize, r0: usize, out: &mut [T]) {
        let rows = out.len();
        assert!(r0 + rows <= ws.rows, "rows beyond the last pass");
        let Some(l) = self.layers.first() else {
            return;
        };
        assert!(col < l.n_in(), "no input column {col}");
        let n_out = l.n_out();
        // dX[r, col] = Σ_o dZ₀[r, o]·W[o, col]; row `col` of the `[in, out]` storage is W[·, col].
        T::gemm(
            rows,
            1,
            n_out,
            T::one(),
            &ws.deltas[0][r0 * n_out..(r0 + rows) * n_out],
            false,
            &l.weight.as_slice()[col * n_out..(col + 1) * n_out],
            false,
            T::zero(),
            out,
        );
    }

    /// Polyak update `self ← (1 − tau)·self + tau·src` (DDPG's soft target update).
    pub fn soft_update(&mut self, src: &Mlp<T>, tau: T) {
        let keep = T::one() - tau;
        for (t, s) in self.layers.iter_mut().zip(&src.layers) {
            let pairs = [
                (t.weight.as_mut_slice(), s.weight.as_slice()),
                (t.bias.as_mut_slice(), s.bias.as_slice()),
            ];
            for (dst, src) in pairs {
                for (a, b) in dst.iter_mut().zip(src) {
                    *a = keep * *a + tau * *b;
                }
            }
        }
    }
}

/// `d ← d ⊙ act'(z)`, with the derivative written in terms of the output `y = act(z)`.
#[inline]
fn mul_act_grad<T: Scalar>(a: Activation, d: &mut [T], y: &[T]) {
    match a {
        Activation::Identity => {}
        Activation::Relu => {
            for (d, y) in d.iter_mut().zip(y) {
                *d = if *y > T::zero() { *d } else { T::zero() };
            }
        }
        Activation::Tanh => {
            for (d, y) in d.iter_mut().zip(y) {
                *d *= T::one() - *y * *y;
            }
        }
    }
}

/// Parameters, gradients, first and second moments of one tensor.
type AdamSlices<'a, T> = (&'a mut [T], &'a [T], &'a mut [T], &'a mut [T]);

/// Adam (Kingma & Ba) with the usual defaults `β1 = 0.9, β2 = 0.999, ε = 1e-8`, updating a
/// network in place.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam<T: Scalar> {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Number of steps taken.
    pub t: u64,
    /// First moments, shaped like [`Grads`].
    pub m: Grads<T>,
    /// Second moments, shaped like [`Grads`].
    pub v: Grads<T>,
}

impl<T: Scalar> Adam<T> {
    pub fn new(net: &Mlp<T>, lr: f64) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: Grads::zeros_like(net),
            v: Grads::zeros_like(net),
        }
    }

    /// One Adam step on `net` with gradients `g` (of the loss to minimise).
    pub fn step(&mut self, net: &mut Mlp<T>, g: &Grads<T>) {
        self.step_impl(net, g, None);
    }

    /// [`Adam::step`] followed by the soft update `target ← (1 − tau)·target + tau·net`, fused
    /// into the same pass over the parameters (bit-identical to the two separate calls).
    pub fn step_with_target(
        &mut self,
        net: &mut Mlp<T>,
        g: &Grads<T>,
        target: &mut Mlp<T>,
        tau: T,
    ) {
        self.step_impl(net, g, Some((target, tau)));
    }

    fn step_impl(&mut self, net: &mut Mlp<T>, g: &Grads<T>, mut target: Option<(&mut Mlp<T>, T)>) {
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        // θ -= lr/bc1 · m / (sqrt(v)/sqrt(bc2) + eps), as PyTorch.
        let c = AdamCoefs {
            step: T::from_f64_lossy(self.lr / bc1),
            inv_sqrt_bc2: T::from_f64_lossy(1.0 / bc2.sqrt()),
            b1: T::from_f64_lossy(self.beta1),
            b2: T::from_f64_lossy(self.beta2),
            one_b1: T::from_f64_lossy(1.0 - self.beta1),
            one_b2: T::from_f64_lossy(1.0 - self.beta2),
            eps: T::from_f64_lossy(self.eps),
            tiny: T::from_f64_lossy(1e-30),
        };
        for (i, layer) in net.layers.iter_mut().enumerate() {
            let params: [AdamSlices<'_, T>; 2] = [
                (
                    layer.weight.as_mut_slice(),
                    &g.weight[i],
                    &mut self.m.weight[i],
                    &mut self.v.weight[i],
                ),
                (
                    layer.bias.as_mut_slice(),
                    &g.bias[i],
                    &mut self.m.bias[i],
                    &mut self.v.bias[i],
                ),
            ];
            match target.as_mut() {
                None => {
                    for (p, gr, m, v) in params {
                        adam_tensor(&c, p, gr, m, v, None);
                    }
                }
                Some((tnet, tau)) => {
                    let tau = *tau;
                    let keep = T::one() - tau;
                    let tl = &mut tnet.layers[i];
                    let targets = [tl.weight.as_mut_slice(), tl.bias.as_mut_slice()];
                    for ((p, gr, m, v), tp) in params.into_iter().zip(targets) {
                        adam_tensor(&c, p, gr, m, v, Some((tp, tau, keep)));
                    }
                }
            }
        }
    }
}

/// One Adam step on one tensor, then (with `target = Some((t, tau, keep))`) its soft target
/// update `t ← keep·t + tau·p`, in one pass. The vector kernel of [`Scalar::adam_prefix`] does a
/// prefix with the same operations in the same order, so the result does not depend on it.
#[inline]
fn adam_tensor<T: Scalar>(
    c: &AdamCoefs<T>,
    p: &mut [T],
    g: &[T],
    m: &mut [T],
    v: &mut [T],
    mut target: Option<(&mut [T], T, T)>,
) {
    let n = p.len();
    assert!(
        g.len() == n && m.len() == n && v.len() == n,
        "Adam: tensor shapes"
    );
    if let Some((t, _, _)) = target.as_ref() {
        assert_eq!(t.len(), n, "Adam: target shape");
    }
    let done = T::adam_prefix(
        c,
        p,
        g,
        m,
        v,
        target
            .as_mut()
            .map(|(t, tau, keep)| (&mut **t, *tau, *keep)),
    );
    adam_scalar(
        c,
        &mut p[done..],
        &g[done..],
        &mut m[done..],
        &mut v[done..],
        target.map(|(t, tau, keep)| (&mut t[done..], tau, keep)),
    );
}

/// The reference loop of [`adam_tensor`].
#[inline]
fn adam_scalar<T: Scalar>(
    c: &AdamCoefs<T>,
    p: &mut [T],
    g: &[T],
    m: &mut [T],
    v: &mut [T],
    target: Option<(&mut [T], T, T)>,
) {
    for (((p, &gr), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        let mi = c.b1 * *m + c.one_b1 * gr;
        let vi = c.b2 * *v + c.one_b2 * gr * gr;
        // Flush moments that can no longer move the parameter to zero: decaying moments of
        // dead units would otherwise turn subnormal, and subnormal arithmetic is ~100× slower
        // (|m| < 1e-30 moves θ by < lr·1e-22, and v < 1e-30 is far below eps²).
        *m = if mi.abs() < c.tiny { T::zero() } else { mi };
        *v = if vi < c.tiny { T::zero() } else { vi };
        *p -= c.step * *m / ((*v).sqrt() * c.inv_sqrt_bc2 + c.eps);
    }
    if let Some((t, tau, keep)) = target {
        for (a, b) in t.iter_mut().zip(p.iter()) {
            *a = keep * *a + tau * *b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn adam_minimises_a_quadratic() {
        // One linear layer y = w·x + b fitted to y = 2x − 1.
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut net: Mlp<f64> = Mlp::init(
            &[1, 1],
            Activation::Relu,
            Activation::Identity,
            0.1,
            &mut rng,
        );
        let mut ws = Workspace::new(&net, 4);
        let mut g = Grads::zeros_like(&net);
        let mut adam = Adam::new(&net, 0.05);
        let xs = [-1.0, 0.0, 1.0, 2.0];
        for _ in 0..2000 {
            let y = net.forward_ws(&mut ws, &xs, 4).to_vec();
            let d: Vec<f64> = y
                .iter()
                .zip(&xs)
                .map(|(y, x)| 2.0 * (y - (2.0 * x - 1.0)) / 4.0)
                .collect();
            net.backward(&mut ws, &d, Some(&mut g), false);
            adam.step(&mut net, &g);
        }
        assert!((net.layers[0].weight[(0, 0)] - 2.0).abs() < 1e-3);
        assert!((net.layers[0].bias[0] + 1.0).abs() < 1e-3);
    }

    #[test]
    fn fused_target_update_is_bit_identical() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let net: Mlp<f32> = Mlp::init(
            &[3, 8, 1],
            Activation::Relu,
            Activation::Tanh,
            0.3,
            &mut rng,
        );
        let tgt0: Mlp<f32> = Mlp::init(
            &[3, 8, 1],
            Activation::Relu,
            Activation::Tanh,
            0.3,
            &mut rng,
        );
        let mut g = Grads::zeros_like(&net);
        for (k, w) in g.weight.iter_mut().flatten().enumerate() {
            *w = (k as f32 * 0.37).sin();
        }
        let (mut a, mut b) = (net.clone(), net.clone());
        let (mut ta, mut tb) = (tgt0.clone(), tgt0.clone());
        let (mut oa, mut ob) = (Adam::new(&net, 1e-3), Adam::new(&net, 1e-3));
        for _ in 0..3 {
            oa.step(&mut a, &g);
            ta.soft_update(&a, 0.01);
            ob.step_with_target(&mut b, &g, &mut tb, 0.01);
        }
        assert_eq!(a, b);
        assert_eq!(ta, tb);
        assert_eq!(oa, ob);
    }

    /// The f32 vector kernel (whole 16-lane blocks) gives the scalar loop's bits, including
    /// flushed, zero, NaN and large moments, with and without the target update.
    #[test]
    fn adam_vector_prefix_matches_scalar_loop() {
        let n = 16 * 5 + 3;
        let vals = |s: f32| -> Vec<f32> { (0..n).map(|i| ((i as f32 + s) * 0.73).sin()).collect() };
        let mut g = vals(0.1);
        g[3] = 0.0;
        g[20] = 1e-20;
        g[21] = f32::NAN;
        g[40] = 1e4;
        let mut m0 = vals(0.2).iter().map(|x| x * 1e-3).collect::<Vec<_>>();
        m0[3] = 1e-31;
        let mut v0 = vals(0.3).iter().map(|x| x * x * 1e-6).collect::<Vec<_>>();
        v0[3] = 1e-31;
        let p0 = vals(0.4);
        let t0 = vals(0.5);
        let c = AdamCoefs {
            step: 1e-3 / 0.1,
            inv_sqrt_bc2: 1.0 / 0.001f32.sqrt(),
            b1: 0.9,
            b2: 0.999,
            one_b1: 0.1,
            one_b2: 0.001,
            eps: 1e-8,
            tiny: 1e-30,
        };
        for with_target in [false, true] {
            let (mut p1, mut m1, mut v1, mut t1) = (p0.clone(), m0.clone(), v0.clone(), t0.clone());
            let (mut p2, mut m2, mut v2, mut t2) = (p0.clone(), m0.clone(), v0.clone(), t0.clone());
            let tgt1 = with_target.then_some((&mut t1[..], 0.01f32, 0.99f32));
            adam_tensor(&c, &mut p1, &g, &mut m1, &mut v1, tgt1);
            let tgt2 = with_target.then_some((&mut t2[..], 0.01f32, 0.99f32));
            adam_scalar(&c, &mut p2, &g, &mut m2, &mut v2, tgt2);
            let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&p1), bits(&p2));
            assert_eq!(bits(&m1), bits(&m2));
            assert_eq!(bits(&v1), bits(&v2));
            assert_eq!(bits(&t1), bits(&t2));
        }
    }

    #[test]
    fn soft_update_interpolates() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a: Mlp<f64> = Mlp::init(
            &[3, 4, 1],
            Activation::Relu,
            Activation::Tanh,
            0.1,
            &mut rng,
        );
        let b: Mlp<f64> = Mlp::init(
            &[3, 4, 1],
            Activation::Relu,
            Activation::Tanh,
            0.1,
            &mut rng,
        );
        let mut t = a.clone();
        t.soft_update(&b, 0.25);
        let w = |m: &Mlp<f64>| m.layers[1].weight[(0, 2)];
        assert!((w(&t) - (0.75 * w(&a) + 0.25 * w(&b))).abs() < 1e-15);
    }

    #[test]
    fn forward_ws_matches_forward_batch() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let net: Mlp<f32> = Mlp::init(
            &[7, 16, 16, 1],
            Activation::Relu,
            Activation::Tanh,
            0.3,
            &mut rng,
        );
        let x: Vec<f32> = (0..5 * 7).map(|i| (i as f32 * 0.13).sin()).collect();
        let mut ws = Workspace::new(&net, 8);
        let y = net.forward_ws(&mut ws, &x, 5).to_vec();
        assert_eq!(y, net.forward_batch(&x, 5));
        for r in 0..5 {
            let one = net.forward_one(&mut ws, &x[r * 7..r * 7 + 7])[0];
            assert!((one - y[r]).abs() < 1e-6, "{one} vs {}", y[r]);
        }
        assert_eq!(net.n_params(), 7 * 16 + 16 + 16 * 16 + 16 + 16 + 1);
    }
}
