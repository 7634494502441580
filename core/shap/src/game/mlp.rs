//! The game of a dense network ([`MlpGame`]): the first layer precomputed per background row,
//! subset tables for complete coalition lists, stable first-layer units linearized for hybrid
//! rows, layers 2.. on blocks of rows.

use super::blocks::accumulate;
use super::check::{check_background, check_mlp};
use super::kernels::{activate, axpy, dot};
use super::{Game, Hybrid, DEFAULT_BLOCK_ROWS};
use crate::{BackgroundSet, ShapError};
use rayon::prelude::*;
use rlshap_nn::{Activation, Mlp, Scalar};

/// The game of a dense network, with the first layer precomputed: for background row `k`,
/// `z1(S, k) = z1(b_k) + Σ_{i∈S} (x_i − b_ki)·W1[:, i]` with `z1(b_k)` cached. For the complete
/// coalition list (exact) the rows of one background row form a subset table — each
/// coalition's `z1` is its parent's (the mask without its highest bit) plus one column update —
/// so layer 1 costs one vector update per row; for other lists (kernel) a row costs |S| updates.
/// Layers 2.. run on cache-sized blocks of rows with [`Scalar::gemm`], a scalar output layer as
/// one fused dot product per row; `v(∅) = Σ_k w_k f(b_k)` is cached.
#[derive(Debug, Clone)]
pub struct MlpGame<T: Scalar> {
    net: Mlp<T>,
    bg: BackgroundSet,
    /// The background in `T`, `[K, M]`.
    bg_t: Vec<T>,
    /// First-layer pre-activation of every background row, `[K, H1]`.
    z1_bg: Vec<T>,
    f_bg: Vec<f64>,
    v_empty: f64,
    block_rows: usize,
    use_table: bool,
    use_groups: bool,
}

impl<T: Scalar> MlpGame<T> {
    pub fn new(net: &Mlp<T>, bg: &BackgroundSet) -> Result<Self, ShapError> {
        check_mlp(net)?;
        check_background(bg, net.n_inputs())?;
        let m = net.n_inputs();
        let k = bg.len();
        let l1 = &net.layers[0];
        let h1 = l1.n_out();
        let bg_t: Vec<T> = bg.rows().iter().map(|&v| T::from_f64_lossy(v)).collect();
        let mut z1_bg = vec![T::zero(); k * h1];
        for r in z1_bg.chunks_exact_mut(h1) {
            r.copy_from_slice(l1.bias.as_slice());
        }
        T::gemm(
            k,
            h1,
            m,
            T::one(),
            &bg_t,
            false,
            l1.weight.as_slice(),
            false,
            T::one(),
            &mut z1_bg,
        );
        let f_bg: Vec<f64> = net
            .forward_batch(&bg_t, k)
            .iter()
            .map(|v| v.to_f64())
            .collect();
        let v_empty = f_bg.iter().zip(bg.weights()).map(|(f, w)| f * w).sum();
        Ok(MlpGame {
            net: net.clone(),
            bg: bg.clone(),
            bg_t,
            z1_bg,
            f_bg,
            v_empty,
            block_rows: DEFAULT_BLOCK_ROWS,
            use_table: true,
            use_groups: true,
        })
    }

    /// Off: evaluate complete coalition lists by the general block path too (for tests and
    /// benchmarks of the two paths).
    pub fn with_subset_table(mut self, on: bool) -> Self {
        self.use_table = on;
        self
    }

    /// Off: evaluate hybrid rows without linearizing the stable first-layer units (see
    /// [`Self::eval_group`]; for tests and benchmarks).
    pub fn with_stable_units(mut self, on: bool) -> Self {
        self.use_groups = on;
        self
    }

    /// Rows per block pushed through layers 2.. (≥ 1).
    pub fn with_block_rows(mut self, rows: usize) -> Self {
        self.block_rows = rows.max(1);
        self
    }

    pub fn block_rows(&self) -> usize {
        self.block_rows
    }

    pub fn net(&self) -> &Mlp<T> {
        &self.net
    }

    /// `f(b_k)` of every background row.
    pub fn background_outputs(&self) -> &[f64] {
        &self.f_bg
    }

    fn widest(&self) -> usize {
        self.net.layers.iter().map(|l| l.n_out()).max().unwrap_or(1)
    }

    /// Evaluates rows `r0..r1` (row `r` = mask `r / K`, background row `r % K`) for any mask
    /// list: layer 1 of a row is the background row's pre-activation plus one column update per
    /// feature of the coalition.
    #[allow(clippy::too_many_arguments)]
    fn eval_rows(
        &self,
        xt: &[T],
        features: &[usize],
        masks: &[u64],
        bufs: &mut (Vec<T>, Vec<T>),
        r0: usize,
        r1: usize,
        out: &mut [f64],
    ) {
        let k = self.bg.len();
        let m = self.net.n_inputs();
        let l1 = &self.net.layers[0];
        let h1 = l1.n_out();
        let w1 = l1.weight.as_slice();
        let rows = r1 - r0;
        let (cur, next) = bufs;
        for (r, z) in (r0..r1).zip(cur.chunks_exact_mut(h1)) {
            let (mi, kb) = (r / k, r % k);
            z.copy_from_slice(&self.z1_bg[kb * h1..(kb + 1) * h1]);
            let b = &self.bg_t[kb * m..(kb + 1) * m];
            let mut bits = masks[mi];
            while bits != 0 {
                let i = features[bits.trailing_zeros() as usize];
                bits &= bits - 1;
                axpy(xt[i] - b[i], &w1[i * h1..(i + 1) * h1], z);
            }
        }
        activate(l1.activation, &mut cur[..rows * h1]);
        self.tail(cur, next, rows, out);
    }

    /// `z1(x)`, the first layer's pre-activation at the state.
    fn z1_of(&self, xt: &[T]) -> Vec<T> {
        let l1 = &self.net.layers[0];
        let h1 = l1.n_out();
        let w1 = l1.weight.as_slice();
        let mut z = l1.bias.as_slice().to_vec();
        for (i, &xi) in xt.iter().enumerate() {
            axpy(xi, &w1[i * h1..(i + 1) * h1], &mut z);
        }
        z
    }

    /// Evaluates hybrid rows: layer 1 of a row is `z1(x)` plus one column update per kept
    /// feature, or the background row's `z1(b_k)` plus one per other feature where `x` and
    /// `b_k` differ, whichever takes fewer updates.
    fn eval_hybrid_rows(
        &self,
        xt: &[T],
        z1x: &[T],
        features: &[usize],
        rows: &[Hybrid],
        bufs: &mut (Vec<T>, Vec<T>),
        out: &mut [f64],
    ) {
        let m = self.net.n_inputs();
        let l1 = &self.net.layers[0];
        let h1 = l1.n_out();
        let w1 = l1.weight.as_slice();
        let (cur, next) = bufs;
        for (h, z) in rows.iter().zip(cur.chunks_exact_mut(h1)) {
            let kb = h.k as usize;
            let b = &self.bg_t[kb * m..(kb + 1) * m];
            let mut rest = 0u64;
            for (j, &i) in features.iter().enumerate() {
                if h.keep & (1 << j) == 0 && xt[i] != b[i] {
                    rest |= 1 << j;
                }
            }
            let (mut bits, from_x) = if h.keep.count_ones() <= rest.count_ones() {
                z.copy_from_slice(z1x);
                (h.keep, true)
            } else {
                z.copy_from_slice(&self.z1_bg[kb * h1..(kb + 1) * h1]);
                (rest, false)
            };
            while bits != 0 {
                let i = features[bits.trailing_zeros() as usize];
                bits &= bits - 1;
                let d = if from_x { b[i] - xt[i] } else { xt[i] - b[i] };
                axpy(d, &w1[i * h1..(i + 1) * h1], z);
            }
        }
        activate(l1.activation, &mut cur[..rows.len() * h1]);
        self.tail(cur, next, rows.len(), out);
    }

    /// Whether the group path ([`Self::eval_group`]) applies: a ReLU first layer feeding a
    /// second layer.
    fn groups_apply(&self) -> bool {
        self.net.layers.len() >= 2 && self.net.layers[0].activation == Activation::Relu
    }

    /// Hybrid rows of one background row `k` (all `rows[..].k` equal), with the first layer's
    /// *stable* units linearized. Every such row is `x` with some of the features `D` where
    /// `b_k` differs from `x` set to `b_k`'s values, so its first-layer pre-activation is
    /// `z1(x) + Σ_{i ∈ kept} e_i` with `e_i = (b_ki − x_i)·W1[:, i]`, and unit `u` ranges over
    /// `[z1(x)_u + Σ_i min(0, e_iu), z1(x)_u + Σ_i max(0, e_iu)]` on all of them. A unit whose
    /// range is `≥ 0` passes its pre-activation through the ReLU unchanged, so its contribution
    /// to layer 2, `W2[u, :]·z1_u`, is affine in the kept set: `A + Σ_{i ∈ kept} B_i` with `A`,
    /// `B_i` computed once for the group; a unit with range `≤ 0` contributes nothing. Only the
    /// remaining *mixed* units go through the layer-2 product, which shrinks its depth from H1
    /// to their number (about half for the actor). Mathematically the same values as
    /// [`Self::eval_hybrid_rows`]; the rounding differs.
    #[allow(clippy::too_many_arguments)]
    fn eval_group(
        &self,
        xt: &[T],
        z1x: &[T],
        features: &[usize],
        rows: &[Hybrid],
        g: &mut GroupScratch<T>,
        out: &mut [f64],
    ) {
        let m = self.net.n_inputs();
        let l1 = &self.net.layers[0];
        let l2 = &self.net.layers[1];
        let (h1, n2) = (l1.n_out(), l2.n_out());
        let w1 = l1.weight.as_slice();
        let w2 = l2.weight.as_slice();
        let kb = rows[0].k as usize;
        let b = &self.bg_t[kb * m..(kb + 1) * m];
        // The differing features: bit j of a row's `keep` is input `features[j]`; `slot[j]` is
        // its index among the differing ones (or none).
        let mut slot = [usize::MAX; 64];
        let mut diff: Vec<usize> = Vec::new();
        for (j, &i) in features.iter().enumerate() {
            if xt[i] != b[i] {
                slot[j] = diff.len();
                diff.push(i);
            }
        }
        let d = diff.len();
        let zero = T::zero();
        // lin: row 0 = z1(x), row 1 + t = e_t, both only on the stable positive units (zero
        // elsewhere); the units' ranges decide which units are which.
        g.lin.clear();
        g.lin.resize((1 + d) * h1, zero);
        for (t, &i) in diff.iter().enumerate() {
            let col = &w1[i * h1..(i + 1) * h1];
            let delta = b[i] - xt[i];
            for (e, &w) in g.lin[(1 + t) * h1..(2 + t) * h1].iter_mut().zip(col) {
                *e = delta * w;
            }
        }
        g.lo.clear();
        g.lo.extend_from_slice(z1x);
        g.hi.clear();
        g.hi.extend_from_slice(z1x);
        for t in 0..d {
            let e = &g.lin[(1 + t) * h1..(2 + t) * h1];
            for ((lo, hi), &v) in g.lo.iter_mut().zip(g.hi.iter_mut()).zip(e) {
                *lo += if v < zero { v } else { zero };
                *hi += if v > zero { v } else { zero };
            }
        }
        g.mixed.clear();
        for (u, &zu) in z1x.iter().enumerate().take(h1) {
            if g.lo[u] >= zero {
                g.lin[u] = zu;
                continue;
            }
            if g.hi[u] > zero {
                g.mixed.push(u);
            }
            for t in 0..=d {
                g.lin[t * h1 + u] = zero;
            }
        }
        let nx = g.mixed.len();
        // The mixed units' e_t (`ex`, d × nx) and layer-2 weights (`wg`, nx × n2); their
        // e_t entries were zeroed in `lin`, so they are recomputed here.
        g.ex.clear();
        for &i in &diff {
            let delta = b[i] - xt[i];
            g.ex.extend(g.mixed.iter().map(|&u| delta * w1[i * h1 + u]));
        }
        g.wg.clear();
        for &u in &g.mixed {
            g.wg.extend_from_slice(&w2[u * n2..(u + 1) * n2]);
        }
        // ab: row 0 = A = b2 + W2ᵀ·z1(x) over the stable units, row 1 + t = B_t = W2ᵀ·e_t.
        g.ab.clear();
        g.ab.resize((1 + d) * n2, zero);
        T::gemm(
            1 + d,
            n2,
            h1,
            T::one(),
            &g.lin,
            false,
            w2,
            false,
            zero,
            &mut g.ab,
        );
        for (a, &bias) in g.ab[..n2].iter_mut().zip(l2.bias.as_slice()) {
            *a += bias;
        }
        // Per row: its kept differing features as a 0/1 row `uk` (d columns).
        let n = rows.len();
        g.uk.clear();
        g.uk.resize(n * d.max(1), zero);
        for (r, hy) in rows.iter().enumerate() {
            let mut bits = hy.keep;
            while bits != 0 {
                let j = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                if slot[j] != usize::MAX {
                    g.uk[r * d + slot[j]] = T::one();
                }
            }
        }
        // h = relu(z1(x)[mixed] + uk·ex); c = A + uk·B + h·wg.
        g.h.resize(n * nx.max(1), zero);
        g.c.resize(n * n2, zero);
        g.zx.clear();
        g.zx.extend(g.mixed.iter().map(|&u| z1x[u]));
        if nx > 0 {
            for h in g.h.chunks_exact_mut(nx).take(n) {
                h.copy_from_slice(&g.zx);
            }
        }
        for c in g.c.chunks_exact_mut(n2).take(n) {
            c.copy_from_slice(&g.ab[..n2]);
        }
        if d > 0 {
            if nx > 0 {
                T::gemm(
                    n,
                    nx,
                    d,
                    T::one(),
                    &g.uk,
                    false,
                    &g.ex,
                    false,
                    T::one(),
                    &mut g.h,
                );
            }
            T::gemm(
                n,
                n2,
                d,
                T::one(),
                &g.uk,
                false,
                &g.ab[n2..],
                false,
                T::one(),
                &mut g.c,
            );
        }
        if nx > 0 {
            activate(Activation::Relu, &mut g.h[..n * nx]);
            T::gemm(
                n,
                n2,
                nx,
                T::one(),
                &g.h[..n * nx],
                false,
                &g.wg,
                false,
                T::one(),
                &mut g.c[..n * n2],
            );
        }
        activate(l2.activation, &mut g.c[..n * n2]);
        self.tail_from(2, &mut g.c, &mut g.next, n, out);
    }

    /// Rows `1..2^m − 1` of the subset table of every background row in `ks` (all coalitions
    /// but ∅ and the full set, in mask order): a row's layer-1 pre-activation is its parent's
    /// (the mask without its highest bit) plus one column update, the same sums in the same
    /// order as [`Self::eval_rows`], so both paths give identical values.
    #[allow(clippy::too_many_arguments)]
    fn eval_table(
        &self,
        xt: &[T],
        features: &[usize],
        ks: std::ops::Range<usize>,
        scratch: &mut TableScratch<T>,
        out: &mut [f64],
    ) {
        let m = self.net.n_inputs();
        let l1 = &self.net.layers[0];
        let h1 = l1.n_out();
        let w1 = l1.weight.as_slice();
        let n_all = 1usize << features.len();
        let n_masks = n_all - 2;
        let TableScratch { cur, next } = scratch;
        for (g, kb) in ks.clone().enumerate() {
            let b = &self.bg_t[kb * m..(kb + 1) * m];
            let z_empty = &self.z1_bg[kb * h1..(kb + 1) * h1];
            // Row `mask − 1` of this background row's slice holds coalition `mask`.
            let block = &mut cur[g * n_masks * h1..(g + 1) * n_masks * h1];
            for mask in 1..n_all - 1 {
                let hb = usize::BITS - 1 - mask.leading_zeros();
                let parent = mask ^ (1 << hb);
                let i = features[hb as usize];
                let (done, rest) = block.split_at_mut((mask - 1) * h1);
                let z = &mut rest[..h1];
                if parent == 0 {
                    z.copy_from_slice(z_empty);
                } else {
                    z.copy_from_slice(&done[(parent - 1) * h1..parent * h1]);
                }
                axpy(xt[i] - b[i], &w1[i * h1..(i + 1) * h1], z);
            }
        }
        let rows = ks.len() * n_masks;
        activate(l1.activation, &mut cur[..rows * h1]);
        self.tail(cur, next, rows, out);
    }

    /// Layers 2.. of `rows` rows whose layer-1 activations are in `cur`; `f` into `out`.
    fn tail(&self, cur: &mut Vec<T>, next: &mut Vec<T>, rows: usize, out: &mut [f64]) {
        self.tail_from(1, cur, next, rows, out);
    }

    /// Layers `first..` of `rows` rows whose layer-`first − 1` activations are in `cur`.
    fn tail_from(
        &self,
        first: usize,
        cur: &mut Vec<T>,
        next: &mut Vec<T>,
        rows: usize,
        out: &mut [f64],
    ) {
        let n_layers = self.net.layers.len();
        let mut width = self.net.layers[first - 1].n_out();
        for (l, layer) in self.net.layers.iter().enumerate().skip(first) {
            let n_out = layer.n_out();
            if l + 1 == n_layers && n_out == 1 {
                // Scalar output: one fused dot product per row.
                let w = layer.weight.as_slice();
                let b = layer.bias[0];
                for (o, a) in out.iter_mut().zip(cur.chunks_exact(width)).take(rows) {
                    *o = layer.activation.apply(b + dot(a, w)).to_f64();
                }
                return;
            }
            if next.len() < rows * n_out {
                next.resize(rows * n_out, T::zero());
            }
            for r in next.chunks_exact_mut(n_out).take(rows) {
                r.copy_from_slice(layer.bias.as_slice());
            }
            T::gemm(
                rows,
                n_out,
                width,
                T::one(),
                &cur[..rows * width],
                false,
                layer.weight.as_slice(),
                false,
                T::one(),
                &mut next[..rows * n_out],
            );
            activate(layer.activation, &mut next[..rows * n_out]);
            std::mem::swap(cur, next);
            width = n_out;
        }
        for (o, v) in out.iter_mut().zip(cur.chunks_exact(width)).take(rows) {
            *o = v[0].to_f64();
        }
    }

    /// `v` for the complete mask list `1..2^m − 1` through the subset tables, in units of
    /// consecutive background rows (about `block_rows` coalition rows per unit).
    fn values_complete(&self, xt: &[T], features: &[usize], parallel: bool) -> Vec<f64> {
        let k = self.bg.len();
        let h1 = self.net.layers[0].n_out();
        let n_all = 1usize << features.len();
        let n_masks = n_all - 2;
        let per_unit = (self.block_rows / n_masks).max(1);
        let n_units = k.div_ceil(per_unit);
        let rows_max = per_unit * n_masks;
        let width = self.widest().max(h1) * rows_max;
        let weights = self.bg.weights();
        let init = || {
            (
                TableScratch {
                    cur: vec![T::zero(); width],
                    next: vec![T::zero(); width],
                },
                vec![0.0; rows_max],
            )
        };
        let unit = |(scratch, out): &mut (TableScratch<T>, Vec<f64>), u: usize| -> Vec<f64> {
            let ks = u * per_unit..k.min((u + 1) * per_unit);
            self.eval_table(xt, features, ks.clone(), scratch, out);
            let mut part = vec![0.0; n_masks];
            for (g, kb) in ks.enumerate() {
                let w = weights[kb];
                for (p, f) in part.iter_mut().zip(&out[g * n_masks..(g + 1) * n_masks]) {
                    *p += w * f;
                }
            }
            part
        };
        let parts: Vec<Vec<f64>> = if parallel {
            (0..n_units).into_par_iter().map_init(init, unit).collect()
        } else {
            let mut s = init();
            (0..n_units).map(|u| unit(&mut s, u)).collect()
        };
        let mut v = vec![0.0; n_masks];
        for part in parts {
            for (a, p) in v.iter_mut().zip(part) {
                *a += p;
            }
        }
        v
    }
}

/// A unit of work of [`MlpGame::eval_hybrids`]: rows `start..end`, by the group path or not.
type Unit = (usize, usize, bool);

/// Fewest rows of one background row for which [`MlpGame::eval_group`] pays for its set-up
/// (about `1 + d` rank-one updates of layer 2's weights).
const GROUP_MIN_ROWS: usize = 16;

/// Buffers of the group path.
#[derive(Default)]
struct GroupScratch<T> {
    lin: Vec<T>,
    lo: Vec<T>,
    hi: Vec<T>,
    zx: Vec<T>,
    mixed: Vec<usize>,
    ab: Vec<T>,
    wg: Vec<T>,
    ex: Vec<T>,
    uk: Vec<T>,
    h: Vec<T>,
    c: Vec<T>,
    next: Vec<T>,
}

/// Buffers of the subset-table path.
struct TableScratch<T> {
    cur: Vec<T>,
    next: Vec<T>,
}

/// Largest subset table (`2^m × H1` values) kept per background row; beyond it, the general
/// block path is used.
const TABLE_LIMIT: usize = 1 << 18;

impl<T: Scalar> Game for MlpGame<T> {
    fn n_features(&self) -> usize {
        self.net.n_inputs()
    }
    fn background(&self) -> &BackgroundSet {
        &self.bg
    }
    fn value_full(&self, x: &[f64]) -> f64 {
        let xt: Vec<T> = x.iter().map(|&v| T::from_f64_lossy(v)).collect();
        self.net.forward(&xt)[0].to_f64()
    }
    fn value_empty(&self) -> f64 {
        self.v_empty
    }
    fn background_values(&self) -> &[f64] {
        &self.f_bg
    }
    fn eval_hybrids(
        &self,
        x: &[f64],
        features: &[usize],
        rows: &[Hybrid],
        parallel: bool,
    ) -> Vec<f64> {
        let xt: Vec<T> = x.iter().map(|&v| T::from_f64_lossy(v)).collect();
        let z1x = self.z1_of(&xt);
        // Units of work, contiguous in `rows`: a long run of one background row (group path),
        // or consecutive short runs (plain path), each at most `block_rows` rows.
        let br = self.block_rows;
        let groups = self.use_groups && self.groups_apply();
        let mut units: Vec<Unit> = Vec::new();
        let mut i = 0;
        while i < rows.len() {
            let mut j = i + 1;
            while j < rows.len() && rows[j].k == rows[i].k {
                j += 1;
            }
            if groups && j - i >= GROUP_MIN_ROWS.min(br) {
                let mut a = i;
                while a < j {
                    let e = j.min(a + br.max(GROUP_MIN_ROWS));
                    units.push((a, e, true));
                    a = e;
                }
            } else {
                match units.last_mut() {
                    Some((s0, e, false)) if *e == i && j - *s0 <= br => *e = j,
                    _ => units.push((i, j, false)),
                }
            }
            i = j;
        }
        let mut out = vec![0.0; rows.len()];
        let mut slices: Vec<(Unit, &mut [f64])> = Vec::with_capacity(units.len());
        let mut rest: &mut [f64] = &mut out;
        for &u in &units {
            let (head, tail) = rest.split_at_mut(u.1 - u.0);
            slices.push((u, head));
            rest = tail;
        }
        let width = self.widest() * br;
        let init = || {
            (
                (vec![T::zero(); width], vec![T::zero(); width]),
                GroupScratch::<T>::default(),
            )
        };
        let run = |(bufs, g): &mut ((Vec<T>, Vec<T>), GroupScratch<T>),
                   ((a, e, group), o): (Unit, &mut [f64])| {
            if group {
                self.eval_group(&xt, &z1x, features, &rows[a..e], g, o);
            } else {
                // Short runs may together exceed one block: split.
                for (c, oc) in (a..e).step_by(br).zip(o.chunks_mut(br)) {
                    let ce = e.min(c + br);
                    self.eval_hybrid_rows(&xt, &z1x, features, &rows[c..ce], bufs, oc);
                }
            }
        };
        if parallel {
            slices.into_par_iter().for_each_init(init, run);
        } else {
            let mut s = init();
            for u in slices {
                run(&mut s, u);
            }
        }
        out
    }
    fn values(&self, x: &[f64], features: &[usize], masks: &[u64], parallel: bool) -> Vec<f64> {
        let xt: Vec<T> = x.iter().map(|&v| T::from_f64_lossy(v)).collect();
        let h1 = self.net.layers[0].n_out();
        let ma = features.len();
        let complete = (2..=20).contains(&ma)
            && masks.len() == (1usize << ma) - 2
            && masks.iter().enumerate().all(|(i, &c)| c == i as u64 + 1);
        if complete && (1usize << ma) * h1 <= TABLE_LIMIT && self.use_table {
            return self.values_complete(&xt, features, parallel);
        }
        let width = self.widest() * self.block_rows;
        accumulate(
            masks.len(),
            self.bg.weights(),
            self.block_rows,
            parallel,
            || (vec![T::zero(); width], vec![T::zero(); width]),
            |bufs, r0, r1, out| self.eval_rows(&xt, features, masks, bufs, r0, r1, out),
        )
    }
}
