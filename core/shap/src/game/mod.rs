//! The function being explained and the interventional coalition game built on it:
//! `v(S) = E_b[f(x_S, b_rest)] = Σ_k w_k f(x_S, b_k,rest)`.
//!
//! The traits ([`Model`], [`Game`]) are here; input validation in `check.rs`, the block
//! drivers shared by the games in `blocks.rs`, the network game in `mlp.rs` (on the vector
//! kernels of `kernels.rs`), the game of any model in `model.rs`.

mod blocks;
mod check;
mod kernels;
mod mlp;
mod model;

pub use check::check_mlp;
pub(crate) use check::{check_background, check_state};
pub use mlp::MlpGame;
pub use model::ModelGame;

use crate::BackgroundSet;
use rlshap_nn::{Mlp, Scalar};

/// A scalar function `f: R^M → R`, the thing explained (for the actor: its action after tanh).
pub trait Model: Sync {
    fn n_inputs(&self) -> usize;
    /// Evaluates `rows` inputs (row-major `[rows, n_inputs]`) into `out[..rows]`.
    fn eval_batch(&self, x: &[f64], rows: usize, out: &mut [f64]);
}

/// Output 0 of a network, computed in the network's precision `T`.
impl<T: Scalar> Model for Mlp<T> {
    fn n_inputs(&self) -> usize {
        Mlp::n_inputs(self)
    }
    fn eval_batch(&self, x: &[f64], rows: usize, out: &mut [f64]) {
        let xt: Vec<T> = x.iter().map(|&v| T::from_f64_lossy(v)).collect();
        let y = self.forward_batch(&xt, rows);
        let n_out = self.n_outputs().max(1);
        for (o, r) in out.iter_mut().zip(y.chunks_exact(n_out)) {
            *o = r[0].to_f64();
        }
    }
}

/// A plain Rust function of `n` inputs as a [`Model`].
pub struct FnModel<F> {
    n: usize,
    f: F,
}

impl<F: Fn(&[f64]) -> f64 + Sync> FnModel<F> {
    pub fn new(n: usize, f: F) -> Self {
        FnModel { n, f }
    }
}

impl<F: Fn(&[f64]) -> f64 + Sync> Model for FnModel<F> {
    fn n_inputs(&self) -> usize {
        self.n
    }
    fn eval_batch(&self, x: &[f64], rows: usize, out: &mut [f64]) {
        for (o, r) in out.iter_mut().zip(x.chunks_exact(self.n)).take(rows) {
            *o = (self.f)(r);
        }
    }
}

/// The interventional game of one model and one background set, evaluated for a state `x`.
///
/// Coalitions are bit masks over a list of *active* features (`features[j]` is the feature of
/// bit `j`); features outside the list take the background's values (which, by construction
/// of the list, equal `x`'s).
pub trait Game: Sync {
    /// Number of model inputs M.
    fn n_features(&self) -> usize;
    fn background(&self) -> &BackgroundSet;
    /// `v(N) = f(x)`.
    fn value_full(&self, x: &[f64]) -> f64;
    /// `v(∅) = Σ_k w_k f(b_k)`, the base value φ0.
    fn value_empty(&self) -> f64;
    /// `v(S)` for every mask; `parallel` spreads blocks of rows over the rayon pool.
    fn values(&self, x: &[f64], features: &[usize], masks: &[u64], parallel: bool) -> Vec<f64>;
    /// `f(b_k)` of every background row (unweighted, background order).
    fn background_values(&self) -> &[f64];
    /// `f` at every hybrid row (unweighted, in order); `parallel` spreads blocks of rows over
    /// the rayon pool. Rows of one background row should be consecutive (the network game
    /// shares work between them).
    fn eval_hybrids(
        &self,
        x: &[f64],
        features: &[usize],
        rows: &[Hybrid],
        parallel: bool,
    ) -> Vec<f64>;
}

/// One row of the single-baseline game of background row `k`: the row's values on the
/// features of `keep` (bit `j` = `features[j]` of the active-feature list), `x`'s values on
/// every other feature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hybrid {
    pub k: u32,
    pub keep: u64,
}

/// Default number of (coalition, background row) rows pushed through the network at once:
/// a 256×256 f32 activation block (256 KiB) plus a 256×256 weight matrix stay in L2.
pub const DEFAULT_BLOCK_ROWS: usize = 256;
