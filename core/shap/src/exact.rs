//! Exact interventional Shapley values: all 2^M coalitions, exact Shapley weights.
//!
//! By default the explainer does less work than the plain enumeration of `2^M × K` rows
//! (the same values up to rounding, see [`ExactExplainer::with_reduction`]): the game is the
//! weighted average of the single-baseline games `v_k(S) = f(x_S, b_k,rest)` and Shapley values
//! are linear in the game, so `φ = Σ_k w_k φ(v_k)`. In `v_k` every feature where `x` and `b_k`
//! agree is a null player, so row `k` needs only the `2^{d_k}` coalitions of its `d_k`
//! differing features; and a hybrid row `(x_S, b_k,rest)` is the same point for every
//! background row with the same values on the features it takes from the background, so each
//! distinct hybrid row is evaluated once (driving data repeats speed limits and distances).

use crate::game::{check_state, Game, Hybrid, MlpGame, Model, ModelGame};
use crate::{BackgroundSet, Explainer, Explanation, ShapError};
use rlshap_nn::{Mlp, Scalar};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Largest number of *varying* features enumerated exactly (2^20 coalitions × K rows).
pub const MAX_EXACT_FEATURES: usize = 20;

/// Largest number of `(background row, coalition)` entries, `Σ_k 2^{d_k}`, of the reduced
/// enumeration (its tables take 4 bytes per entry); beyond it the plain enumeration runs.
const MAX_REDUCED_ENTRIES: usize = 1 << 24;

/// Exact Shapley values of the game `v(S) = E_b[f(x_S, b_rest)]`:
/// `φ_i = Σ_{S ⊆ N∖{i}} |S|!(M−|S|−1)!/M! · (v(S∪{i}) − v(S))`, base value `φ0 = v(∅)`.
///
/// A feature whose value in `x` equals its value in every background row is a null player
/// (`v(S∪{i}) = v(S)` for all S): it gets exactly 0 and is left out of the enumeration, which
/// leaves every other Shapley value unchanged.
#[derive(Debug, Clone)]
pub struct ExactExplainer<G> {
    game: G,
    parallel: bool,
    reduce: bool,
}

impl<T: Scalar> ExactExplainer<MlpGame<T>> {
    /// Exact explainer of a network's output against a background.
    pub fn new(net: &Mlp<T>, bg: &BackgroundSet) -> Result<Self, ShapError> {
        Ok(Self::from_game(MlpGame::new(net, bg)?))
    }

    /// Shapley values against one reference state (the game `v(S) = f(x_S, r_rest)`).
    pub fn baseline(net: &Mlp<T>, reference: &[f64]) -> Result<Self, ShapError> {
        Self::new(net, &BackgroundSet::single(reference)?)
    }

    /// Linearize the first layer's stable units (default on; see [`MlpGame::with_stable_units`]).
    pub fn with_stable_units(mut self, on: bool) -> Self {
        self.game = self.game.with_stable_units(on);
        self
    }

    /// Rows per block pushed through the hidden layers (see [`MlpGame::with_block_rows`]).
    pub fn with_block_rows(mut self, rows: usize) -> Self {
        self.game = self.game.with_block_rows(rows);
        self
    }
}

impl<M: Model> ExactExplainer<ModelGame<M>> {
    /// Exact explainer of any [`Model`] (no first-layer shortcut).
    pub fn for_model(model: M, bg: &BackgroundSet) -> Result<Self, ShapError> {
        Ok(Self::from_game(ModelGame::new(model, bg)?))
    }
}

impl<G: Game> ExactExplainer<G> {
    pub fn from_game(game: G) -> Self {
        ExactExplainer {
            game,
            parallel: false,
            reduce: true,
        }
    }

    /// On (default): per-background-row null players and each distinct hybrid row evaluated
    /// once (see the module documentation). Off: the plain enumeration of all `2^m − 2`
    /// coalitions of the varying features against every background row. Both give the same
    /// values up to rounding (≈ 1e-15 in f64).
    pub fn with_reduction(mut self, on: bool) -> Self {
        self.reduce = on;
        self
    }

    /// Spread the coalition blocks of one state over the rayon pool.
    pub fn with_parallel(mut self, parallel: bool) -> Self {
        self.parallel = parallel;
        self
    }

    pub fn game(&self) -> &G {
        &self.game
    }
}

impl<G: Game> Explainer for ExactExplainer<G> {
    fn n_features(&self) -> usize {
        self.game.n_features()
    }

    fn base_value(&self) -> f64 {
        self.game.value_empty()
    }

    fn explain(&self, x: &[f64]) -> Result<Explanation, ShapError> {
        let m = self.game.n_features();
        check_state(x, m)?;
        let active = varying_features(x, self.game.background());
        if active.len() > MAX_EXACT_FEATURES {
            return Err(ShapError::TooManyFeatures(active.len()));
        }
        let fx = self.game.value_full(x);
        let v0 = self.game.value_empty();
        let mut phi = vec![0.0; m];
        let ma = active.len();
        let reduced = if ma > 0 && self.reduce {
            reduced_phi(&self.game, x, &active, fx, self.parallel)
        } else {
            None
        };
        if let Some(p) = reduced {
            for (j, p) in p.into_iter().enumerate() {
                phi[active[j]] = p;
            }
        } else if ma > 0 {
            let full: u64 = (1u64 << ma) - 1;
            let masks: Vec<u64> = (1..full).collect();
            let inner = self.game.values(x, &active, &masks, self.parallel);
            let mut v = Vec::with_capacity(1 << ma);
            v.push(v0);
            v.extend_from_slice(&inner);
            v.push(fx);
            for (j, p) in shapley_from_values(ma, &v).into_iter().enumerate() {
                phi[active[j]] = p;
            }
        }
        Ok(Explanation {
            base_value: v0,
            fx,
            phi,
        })
    }
}

/// The Shapley values of the active features by the reduced enumeration (module
/// documentation), or `None` if its tables would be too large.
fn reduced_phi<G: Game>(
    game: &G,
    x: &[f64],
    active: &[usize],
    fx: f64,
    parallel: bool,
) -> Option<Vec<f64>> {
    let bg = game.background();
    let k_rows = bg.len();
    let ma = active.len();
    // diff[k]: the active features (bits over `active`) where b_k differs from x.
    let diff: Vec<u64> = (0..k_rows)
        .map(|k| {
            let b = bg.row(k);
            active
                .iter()
                .enumerate()
                .filter(|&(_, &i)| b[i] != x[i])
                .fold(0u64, |d, (j, _)| d | 1 << j)
        })
        .collect();
    let entries: usize = diff.iter().map(|d| 1usize << d.count_ones()).sum();
    if entries > MAX_REDUCED_ENTRIES {
        return None;
    }
    // vid[k·ma + j]: an id of the value b_k[active[j]], equal ids for equal values, distinct
    // across features.
    let mut vid = vec![0u32; k_rows * ma];
    let mut next_id = 0u32;
    let mut order: Vec<usize> = (0..k_rows).collect();
    for (j, &i) in active.iter().enumerate() {
        // `+ 0.0` maps −0.0 to 0.0, which compare equal.
        let val = |k: usize| bg.row(k)[i] + 0.0;
        order.sort_by(|&a, &b| val(a).total_cmp(&val(b)));
        let mut prev = None;
        for &k in &order {
            if prev != Some(val(k)) {
                next_id += 1;
                prev = Some(val(k));
            }
            vid[k * ma + j] = next_id;
        }
    }
    // Hybrid classes: 0 is x itself; a class is (its parent class, the value taken at its
    // highest kept feature), so equal hybrid rows get one class. `class[start[k] + u]` is
    // the class of background row k's hybrid that keeps the features of local mask u.
    #[derive(Clone, Copy)]
    enum Src {
        X,
        Background(usize),
        Eval(usize),
    }
    let mut srcs = vec![Src::X];
    let mut rows: Vec<Hybrid> = Vec::new();
    let mut map: HashMap<u64, u32, BuildHasherDefault<MixHasher>> =
        HashMap::with_capacity_and_hasher(entries, Default::default());
    let mut class: Vec<u32> = Vec::with_capacity(entries);
    let mut start = Vec::with_capacity(k_rows);
    let mut pos = Vec::with_capacity(ma);
    for (k, &d) in diff.iter().enumerate() {
        start.push(class.len());
        bit_positions(d, &mut pos);
        let n = pos.len();
        let base = class.len();
        class.push(0);
        for u in 1..1usize << n {
            let hb = (usize::BITS - 1 - u.leading_zeros()) as usize;
            let parent = class[base + (u ^ (1 << hb))];
            let key = u64::from(parent) << 32 | u64::from(vid[k * ma + pos[hb]]);
            let c = *map.entry(key).or_insert_with(|| {
                let id = srcs.len() as u32;
                if u == (1 << n) - 1 {
                    srcs.push(Src::Background(k));
                } else {
                    let keep = (0..n)
                        .filter(|&b| u & (1 << b) != 0)
                        .fold(0u64, |m, b| m | 1 << pos[b]);
                    srcs.push(Src::Eval(rows.len()));
                    rows.push(Hybrid { k: k as u32, keep });
                }
                id
            });
            class.push(c);
        }
    }
    let evals = game.eval_hybrids(x, active, &rows, parallel);
    let f_bg = game.background_values();
    let value: Vec<f64> = srcs
        .iter()
        .map(|s| match *s {
            Src::X => fx,
            Src::Background(k) => f_bg[k],
            Src::Eval(r) => evals[r],
        })
        .collect();
    let mut phi = vec![0.0; ma];
    let mut v = Vec::new();
    for (k, &d) in diff.iter().enumerate() {
        bit_positions(d, &mut pos);
        let n = pos.len();
        if n == 0 {
            continue;
        }
        // v[t]: coalition t (x's values) of the row's players = the hybrid keeping the rest.
        let full = (1usize << n) - 1;
        v.clear();
        v.extend((0..=full).map(|t| value[class[start[k] + (full ^ t)] as usize]));
        let w = bg.weights()[k];
        for (b, p) in shapley_from_values(n, &v).into_iter().enumerate() {
            phi[pos[b]] += w * p;
        }
    }
    Some(phi)
}

/// The set bits of `d`, lowest first.
fn bit_positions(mut d: u64, out: &mut Vec<usize>) {
    out.clear();
    while d != 0 {
        out.push(d.trailing_zeros() as usize);
        d &= d - 1;
    }
}

/// A hasher for the `u64` keys of the hybrid classes (SplitMix64's finalizer): std's SipHash
/// costs more than the rest of the bookkeeping.
#[derive(Default)]
struct MixHasher(u64);

impl Hasher for MixHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(self.0 ^ u64::from(b));
        }
    }
    fn write_u64(&mut self, v: u64) {
        let mut z = v.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        self.0 = z ^ (z >> 31);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

/// Features whose value in `x` differs from at least one background row, in order.
pub fn varying_features(x: &[f64], bg: &BackgroundSet) -> Vec<usize> {
    (0..bg.n_features())
        .filter(|&i| (0..bg.len()).any(|k| bg.row(k)[i] != x[i]))
        .collect()
}

/// Shapley values of an `m`-player game given as `v[mask]` for all `2^m` masks (bit j set ⇒
/// player j in the coalition), accumulated in f64.
pub fn shapley_from_values(m: usize, v: &[f64]) -> Vec<f64> {
    assert_eq!(v.len(), 1usize << m, "one value per coalition");
    // w[s] = s!(m−s−1)!/m! = 1 / (m · C(m−1, s)).
    let mut w = vec![0.0; m];
    let mut binom = 1.0f64; // C(m−1, s)
    for (s, ws) in w.iter_mut().enumerate() {
        *ws = 1.0 / (m as f64 * binom);
        binom = binom * (m - 1 - s) as f64 / (s + 1) as f64;
    }
    let mut phi = vec![0.0; m];
    for (mask, &vs) in v.iter().enumerate() {
        let s = mask.count_ones() as usize;
        if s == m {
            continue;
        }
        let ws = w[s];
        for (j, p) in phi.iter_mut().enumerate() {
            if mask & (1 << j) == 0 {
                *p += ws * (v[mask | (1 << j)] - vs);
            }
        }
    }
    phi
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapley_of_a_two_player_game() {
        // v(∅)=0, v({0})=1, v({1})=2, v({0,1})=6: φ0 = (1 + 4)/2, φ1 = (2 + 5)/2.
        let phi = shapley_from_values(2, &[0.0, 1.0, 2.0, 6.0]);
        assert_eq!(phi, vec![2.5, 3.5]);
    }
}
