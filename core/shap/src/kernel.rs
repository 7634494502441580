//! Kernel SHAP (Lundberg & Lee 2017): the Shapley values as the weighted least-squares fit of
//! the coalition values with the Shapley kernel, under the efficiency constraint
//! `Σ φ_i = f(x) − φ0`. Coalition sizes are enumerated completely from the outside in while the
//! budget allows, the rest is sampled in complementary pairs — the scheme of shap's
//! `KernelExplainer` (without its optional L1 feature selection). With a budget of at least
//! `2^M − 2` coalitions every coalition is enumerated and the result is the exact Shapley value.

use crate::exact::varying_features;
use crate::game::{check_state, Game, MlpGame, Model, ModelGame};
use crate::{BackgroundSet, Explainer, Explanation, ShapError};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_nn::{Mlp, Scalar};
use std::collections::HashMap;

/// shap's default budget: `2M + 2048` coalitions.
pub fn default_samples(m: usize) -> usize {
    2 * m + 2048
}

/// Largest number of varying features Kernel SHAP handles (masks are `u64`).
pub const MAX_KERNEL_FEATURES: usize = 62;

#[derive(Debug, Clone)]
pub struct KernelExplainer<G> {
    game: G,
    samples: usize,
    seed: u64,
    parallel: bool,
}

impl<T: Scalar> KernelExplainer<MlpGame<T>> {
    pub fn new(net: &Mlp<T>, bg: &BackgroundSet, samples: usize) -> Result<Self, ShapError> {
        Self::from_game(MlpGame::new(net, bg)?, samples)
    }
}

impl<M: Model> KernelExplainer<ModelGame<M>> {
    pub fn for_model(model: M, bg: &BackgroundSet, samples: usize) -> Result<Self, ShapError> {
        Self::from_game(ModelGame::new(model, bg)?, samples)
    }
}

impl<G: Game> KernelExplainer<G> {
    /// `samples`: the budget of coalitions (besides ∅ and the full set) evaluated per state.
    pub fn from_game(game: G, samples: usize) -> Result<Self, ShapError> {
        if samples == 0 {
            return Err(ShapError::ZeroSamples);
        }
        Ok(KernelExplainer {
            game,
            samples,
            seed: 0,
            parallel: false,
        })
    }

    /// Seed of the coalition sampling (every state uses the same stream).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    pub fn with_parallel(mut self, parallel: bool) -> Self {
        self.parallel = parallel;
        self
    }

    pub fn game(&self) -> &G {
        &self.game
    }
}

impl<G: Game> Explainer for KernelExplainer<G> {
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
        if active.len() > MAX_KERNEL_FEATURES {
            return Err(ShapError::TooManyFeatures(active.len()));
        }
        let fx = self.game.value_full(x);
        let v0 = self.game.value_empty();
        let mut phi = vec![0.0; m];
        let ma = active.len();
        if ma == 1 {
            phi[active[0]] = fx - v0;
        } else if ma > 1 {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
            let (masks, weights) = kernel_coalitions(ma, self.samples, &mut rng);
            let v = self.game.values(x, &active, &masks, self.parallel);
            let sol = solve_constrained(ma, &masks, &weights, &v, v0, fx)?;
            for (j, p) in sol.into_iter().enumerate() {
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

fn binomial(n: usize, k: usize) -> f64 {
    let k = k.min(n - k);
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// All masks of `m` bits with `s` ones, in increasing order (Gosper's hack).
fn subsets_of_size(m: usize, s: usize, mut f: impl FnMut(u64)) {
    if s == 0 || s > m {
        return;
    }
    let limit = 1u64 << m;
    let mut c: u64 = (1u64 << s) - 1;
    while c < limit {
        f(c);
        let u = c & c.wrapping_neg();
        let v = c + u;
        c = v + (((v ^ c) / u) >> 2);
    }
}

/// The coalitions (neither ∅ nor full) and their regression weights for `m ≥ 2` players.
pub fn kernel_coalitions(m: usize, samples: usize, rng: &mut ChaCha8Rng) -> (Vec<u64>, Vec<f64>) {
    let full: u64 = if m >= 64 { u64::MAX } else { (1u64 << m) - 1 };
    let n_all = if m >= 62 {
        usize::MAX
    } else {
        (1usize << m) - 2
    };
    let mut masks = Vec::new();
    let mut weights = Vec::new();
    if samples >= n_all {
        // Every coalition with its Shapley-kernel weight (m−1)/(C(m,s)·s·(m−s)), in mask order
        // (the order the network game evaluates fastest).
        let w: Vec<f64> = (0..m)
            .map(|s| {
                if s == 0 {
                    0.0
                } else {
                    (m - 1) as f64 / (binomial(m, s) * (s * (m - s)) as f64)
                }
            })
            .collect();
        for c in 1..full {
            masks.push(c);
            weights.push(w[c.count_ones() as usize]);
        }
        return (masks, weights);
    }
    // shap's scheme: sizes s and m−s are handled together.
    let n_sizes = m / 2; // ceil((m−1)/2)
    let n_paired = (m - 1) / 2; // floor((m−1)/2)
    let mut size_w: Vec<f64> = (1..=n_sizes)
        .map(|s| (m - 1) as f64 / (s * (m - s)) as f64)
        .collect();
    for w in size_w.iter_mut().take(n_paired) {
        *w *= 2.0;
    }
    let total: f64 = size_w.iter().sum();
    for w in size_w.iter_mut() {
        *w /= total;
    }
    let mut remaining = size_w.clone();
    let mut left = samples as f64;
    let mut n_full_sizes = 0;
    for s in 1..=n_sizes {
        let paired = s <= n_paired;
        let n_subsets = binomial(m, s) * if paired { 2.0 } else { 1.0 };
        if left * remaining[s - 1] / n_subsets < 1.0 - 1e-8 {
            break;
        }
        n_full_sizes += 1;
        left -= n_subsets;
        if remaining[s - 1] < 1.0 {
            let scale = 1.0 - remaining[s - 1];
            for r in remaining.iter_mut() {
                *r /= scale;
            }
        }
        let mut w = size_w[s - 1] / binomial(m, s);
        if paired {
            w /= 2.0;
        }
        subsets_of_size(m, s, |c| {
            masks.push(c);
            weights.push(w);
            if paired {
                masks.push(full ^ c);
                weights.push(w);
            }
        });
    }
    let n_fixed = masks.len();
    let mut left = samples.saturating_sub(n_fixed);
    if n_full_sizes < n_sizes && left > 0 {
        // Sample the remaining sizes (a paired size draws a coalition and its complement).
        let mut p: Vec<f64> = size_w.clone();
        for w in p.iter_mut().take(n_paired) {
            *w /= 2.0;
        }
        let p = &p[n_full_sizes..];
        let p_total: f64 = p.iter().sum();
        let mut index: HashMap<u64, usize> = HashMap::new();
        let mut counts: Vec<f64> = Vec::new();
        let mut sampled: Vec<u64> = Vec::new();
        let mut add = |c: u64, left: &mut usize| match index.get(&c) {
            Some(&i) => counts[i] += 1.0,
            None => {
                index.insert(c, sampled.len());
                sampled.push(c);
                counts.push(1.0);
                *left -= 1;
            }
        };
        let mut perm: Vec<usize> = (0..m).collect();
        for _ in 0..samples.saturating_mul(4) {
            if left == 0 {
                break;
            }
            let mut u = rng.random::<f64>() * p_total;
            let mut idx = p.len() - 1;
            for (i, pi) in p.iter().enumerate() {
                if u < *pi {
                    idx = i;
                    break;
                }
                u -= pi;
            }
            let s = idx + n_full_sizes + 1;
            // Random subset of size s: partial Fisher–Yates.
            for i in 0..s {
                let j = rng.random_range(i..m);
                perm.swap(i, j);
            }
            let c = perm[..s].iter().fold(0u64, |acc, &i| acc | (1u64 << i));
            add(c, &mut left);
            if left > 0 && s <= n_paired {
                add(full ^ c, &mut left);
            }
        }
        let weight_left: f64 = size_w[n_full_sizes..].iter().sum();
        let count_total: f64 = counts.iter().sum();
        for (c, n) in sampled.into_iter().zip(counts) {
            masks.push(c);
            weights.push(n * weight_left / count_total);
        }
    }
    (masks, weights)
}

/// Weighted least squares of `v(S) − v0 ≈ Σ_{i∈S} φ_i` under `Σ φ_i = fx − v0`, eliminating the
/// last player: `φ_last = Δ − Σ_{j<last} φ_j`.
fn solve_constrained(
    m: usize,
    masks: &[u64],
    weights: &[f64],
    v: &[f64],
    v0: f64,
    fx: f64,
) -> Result<Vec<f64>, ShapError> {
    let delta = fx - v0;
    let last = m - 1;
    let mut a = DMatrix::<f64>::zeros(last, last);
    let mut c = DVector::<f64>::zeros(last);
    let mut e = vec![0.0; last];
    for ((&mask, &w), &vs) in masks.iter().zip(weights).zip(v) {
        let zl = ((mask >> last) & 1) as f64;
        for (j, ej) in e.iter_mut().enumerate() {
            *ej = ((mask >> j) & 1) as f64 - zl;
        }
        let y = vs - v0 - zl * delta;
        for i in 0..last {
            if e[i] == 0.0 {
                continue;
            }
            c[i] += w * e[i] * y;
            for j in 0..last {
                a[(i, j)] += w * e[i] * e[j];
            }
        }
    }
    let sol = match a.clone().cholesky() {
        Some(ch) => ch.solve(&c),
        None => a
            .svd(true, true)
            .solve(&c, 1e-12)
            .map_err(|_| ShapError::Singular)?,
    };
    if sol.iter().any(|s| !s.is_finite()) {
        return Err(ShapError::Singular);
    }
    let mut phi: Vec<f64> = sol.iter().copied().collect();
    let rest: f64 = phi.iter().sum();
    phi.push(delta - rest);
    Ok(phi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gosper_enumerates_every_subset_once() {
        for m in 1..10 {
            for s in 1..=m {
                let mut seen = Vec::new();
                subsets_of_size(m, s, |c| seen.push(c));
                assert_eq!(seen.len() as f64, binomial(m, s));
                assert!(seen
                    .iter()
                    .all(|c| c.count_ones() as usize == s && *c < 1 << m));
                assert!(seen.windows(2).all(|w| w[0] < w[1]));
            }
        }
    }

    #[test]
    fn sampled_coalitions_respect_the_budget_and_total_weight() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (masks, w) = kernel_coalitions(12, 500, &mut rng);
        assert!(masks.len() <= 500 && masks.len() > 400, "{}", masks.len());
        assert!(masks.iter().all(|&c| c != 0 && c != (1 << 12) - 1));
        let mut uniq = masks.clone();
        uniq.sort_unstable();
        uniq.dedup();
        assert_eq!(uniq.len(), masks.len());
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}
