//! Exact interventional Shapley values: all 2^M coalitions, exact Shapley weights.

use crate::game::{check_state, Game, MlpGame, Model, ModelGame};
use crate::{BackgroundSet, Explainer, Explanation, ShapError};
use rlshap_nn::{Mlp, Scalar};

/// Largest number of *varying* features enumerated exactly (2^20 coalitions × K rows).
pub const MAX_EXACT_FEATURES: usize = 20;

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
        }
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
        if ma > 0 {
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
