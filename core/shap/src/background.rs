//! The background set B: the rows that "absent" features are drawn from, with optional weights,
//! and its weighted k-means summary.

use crate::ShapError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Background rows (row-major `[K, n_features]`, in the model's input units) with weights that
/// sum to 1. Built only through [`BackgroundSet::new`], which checks every value.
#[derive(Debug, Clone, PartialEq)]
pub struct BackgroundSet {
    n_features: usize,
    rows: Vec<f64>,
    weights: Vec<f64>,
    uniform: bool,
}

impl BackgroundSet {
    /// `rows` is row-major `[K, n_features]`; `weights` (one per row, ≥ 0, not all 0) are
    /// normalized to sum 1; `None` means equal weights.
    pub fn new(
        n_features: usize,
        rows: Vec<f64>,
        weights: Option<Vec<f64>>,
    ) -> Result<Self, ShapError> {
        if n_features == 0 {
            return Err(ShapError::NoFeatures(n_features));
        }
        if rows.is_empty() {
            return Err(ShapError::EmptyBackground);
        }
        if rows.len() % n_features != 0 {
            return Err(ShapError::RaggedBackground {
                len: rows.len(),
                n_features,
            });
        }
        check_finite("background", &rows, n_features)?;
        let k = rows.len() / n_features;
        let (weights, uniform) = match weights {
            None => (vec![1.0 / k as f64; k], true),
            Some(w) => {
                if w.len() != k {
                    return Err(ShapError::BadWeights(format!(
                        "{} weights for {k} rows",
                        w.len()
                    )));
                }
                if let Some((i, v)) = w
                    .iter()
                    .enumerate()
                    .find(|(_, v)| !v.is_finite() || **v < 0.0)
                {
                    return Err(ShapError::BadWeights(format!(
                        "row {i}: weight {v} (weights must be finite and ≥ 0)"
                    )));
                }
                let total: f64 = w.iter().sum();
                if total <= 0.0 || !total.is_finite() {
                    return Err(ShapError::BadWeights(format!(
                        "the weights sum to {total}, not a positive number"
                    )));
                }
                (w.iter().map(|v| v / total).collect(), false)
            }
        };
        Ok(BackgroundSet {
            n_features,
            rows,
            weights,
            uniform,
        })
    }

    /// A background of one reference state (weight 1): Shapley values against a baseline.
    pub fn single(reference: &[f64]) -> Result<Self, ShapError> {
        Self::new(reference.len(), reference.to_vec(), None)
    }

    pub fn n_features(&self) -> usize {
        self.n_features
    }

    /// Number of rows K.
    pub fn len(&self) -> usize {
        self.rows.len() / self.n_features
    }

    /// Never true (an empty background is rejected); here for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Row-major `[K, n_features]`.
    pub fn rows(&self) -> &[f64] {
        &self.rows
    }

    pub fn row(&self, k: usize) -> &[f64] {
        &self.rows[k * self.n_features..(k + 1) * self.n_features]
    }

    /// Normalized weights (sum 1).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// True when every row has the same weight (no weights were given).
    pub fn is_uniform(&self) -> bool {
        self.uniform
    }

    /// Weighted mean row `E[b]`.
    pub fn mean(&self) -> Vec<f64> {
        let mut m = vec![0.0; self.n_features];
        for (r, w) in self.rows.chunks_exact(self.n_features).zip(&self.weights) {
            for (mi, ri) in m.iter_mut().zip(r) {
                *mi += w * ri;
            }
        }
        m
    }

    /// Weighted k-means summary to at most `k` centroids (k-means++ seeding from `seed`, then
    /// Lloyd iterations until the assignment is stable), each centroid weighted by the total
    /// weight of its cluster (empty clusters are dropped). With `round_values` every centroid
    /// coordinate is moved to the nearest value that feature takes in the data, as
    /// `shap.kmeans(round_values=True)` does (so e.g. speed limits stay real limits). A request
    /// for at least as many centroids as rows returns the rows unchanged.
    pub fn kmeans(&self, k: usize, round_values: bool, seed: u64) -> Result<Self, ShapError> {
        if k == 0 {
            return Err(ShapError::ZeroCentroids);
        }
        let n = self.len();
        let d = self.n_features;
        if k >= n {
            return Ok(self.clone());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dist2 =
            |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
        // k-means++: first centre by weight, then by weight × squared distance.
        let mut centres: Vec<f64> = Vec::with_capacity(k * d);
        let first = sample_index(&self.weights, &mut rng);
        centres.extend_from_slice(self.row(first));
        let mut best: Vec<f64> = (0..n)
            .map(|i| dist2(self.row(i), self.row(first)))
            .collect();
        while centres.len() < k * d {
            let score: Vec<f64> = best.iter().zip(&self.weights).map(|(a, w)| a * w).collect();
            if score.iter().sum::<f64>() <= 0.0 {
                break; // fewer distinct rows than k
            }
            let next = sample_index(&score, &mut rng);
            centres.extend_from_slice(self.row(next));
            for (i, b) in best.iter_mut().enumerate() {
                *b = b.min(dist2(self.row(i), self.row(next)));
            }
        }
        let kc = centres.len() / d;
        let mut assign = vec![usize::MAX; n];
        for _ in 0..300 {
            let mut changed = false;
            for (i, a) in assign.iter_mut().enumerate() {
                let r = self.row(i);
                let mut arg = 0;
                let mut bd = f64::INFINITY;
                for c in 0..kc {
                    let dd = dist2(r, &centres[c * d..(c + 1) * d]);
                    if dd < bd {
                        bd = dd;
                        arg = c;
                    }
                }
                if *a != arg {
                    *a = arg;
                    changed = true;
                }
            }
            // Update: weighted means (a centre without weight keeps its place).
            let mut sum = vec![0.0; kc * d];
            let mut wsum = vec![0.0; kc];
            for (i, &c) in assign.iter().enumerate() {
                let w = self.weights[i];
                wsum[c] += w;
                for (s, v) in sum[c * d..(c + 1) * d].iter_mut().zip(self.row(i)) {
                    *s += w * v;
                }
            }
            for c in 0..kc {
                if wsum[c] > 0.0 {
                    for j in 0..d {
                        centres[c * d + j] = sum[c * d + j] / wsum[c];
                    }
                }
            }
            if !changed {
                break;
            }
        }
        let mut wsum = vec![0.0; kc];
        for (i, &c) in assign.iter().enumerate() {
            wsum[c] += self.weights[i];
        }
        let mut rows = Vec::with_capacity(kc * d);
        let mut weights = Vec::with_capacity(kc);
        for c in 0..kc {
            if wsum[c] > 0.0 {
                rows.extend_from_slice(&centres[c * d..(c + 1) * d]);
                weights.push(wsum[c]);
            }
        }
        if round_values {
            for j in 0..d {
                let mut vals: Vec<f64> = (0..n).map(|i| self.rows[i * d + j]).collect();
                vals.sort_by(f64::total_cmp);
                vals.dedup();
                for r in rows.chunks_exact_mut(d) {
                    r[j] = nearest(&vals, r[j]);
                }
            }
        }
        BackgroundSet::new(d, rows, Some(weights))
    }
}

/// Index drawn with probability proportional to `w` (not all zero).
fn sample_index(w: &[f64], rng: &mut ChaCha8Rng) -> usize {
    let total: f64 = w.iter().sum();
    let mut u = rng.random::<f64>() * total;
    for (i, wi) in w.iter().enumerate() {
        if u < *wi {
            return i;
        }
        u -= wi;
    }
    // Rounding left u just above the last positive weight.
    w.iter().rposition(|&x| x > 0.0).unwrap_or(0)
}

/// The value in sorted, non-empty `vals` closest to `x`.
fn nearest(vals: &[f64], x: f64) -> f64 {
    let i = vals.partition_point(|&v| v < x);
    match (i.checked_sub(1).map(|j| vals[j]), vals.get(i)) {
        (Some(lo), Some(&hi)) => {
            if x - lo <= hi - x {
                lo
            } else {
                hi
            }
        }
        (Some(lo), None) => lo,
        (None, Some(&hi)) => hi,
        (None, None) => x,
    }
}

/// Errors on the first NaN/±inf of a row-major table.
pub(crate) fn check_finite(
    what: &'static str,
    values: &[f64],
    n_features: usize,
) -> Result<(), ShapError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(p) => Err(ShapError::NonFinite {
            what,
            row: p / n_features.max(1),
            feature: p % n_features.max(1),
            value: values[p],
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_backgrounds() {
        assert_eq!(
            BackgroundSet::new(2, vec![], None),
            Err(ShapError::EmptyBackground)
        );
        assert!(matches!(
            BackgroundSet::new(2, vec![1.0, 2.0, 3.0], None),
            Err(ShapError::RaggedBackground { .. })
        ));
        assert!(matches!(
            BackgroundSet::new(2, vec![1.0, f64::NAN], None),
            Err(ShapError::NonFinite {
                row: 0,
                feature: 1,
                ..
            })
        ));
        assert!(matches!(
            BackgroundSet::new(1, vec![1.0, 2.0], Some(vec![0.0, 0.0])),
            Err(ShapError::BadWeights(_))
        ));
        assert!(matches!(
            BackgroundSet::new(1, vec![1.0, 2.0], Some(vec![1.0, -1.0])),
            Err(ShapError::BadWeights(_))
        ));
        assert!(matches!(
            BackgroundSet::new(1, vec![1.0, 2.0], Some(vec![1.0])),
            Err(ShapError::BadWeights(_))
        ));
        let b = BackgroundSet::new(1, vec![1.0, 2.0], None).expect("valid");
        assert_eq!(b.kmeans(0, false, 0), Err(ShapError::ZeroCentroids));
    }

    #[test]
    fn weights_are_normalized_and_mean_is_weighted() {
        let b =
            BackgroundSet::new(2, vec![0.0, 1.0, 4.0, 3.0], Some(vec![3.0, 1.0])).expect("valid");
        assert_eq!(b.weights(), &[0.75, 0.25]);
        assert_eq!(b.mean(), vec![1.0, 1.5]);
        assert!(!b.is_uniform());
    }

    #[test]
    fn kmeans_finds_separated_clusters_and_keeps_total_weight() {
        // Three tight clusters of 10, 20 and 30 points around (0,0), (10,0), (0,10).
        let mut rows = Vec::new();
        let centres = [(0.0, 0.0, 10), (10.0, 0.0, 20), (0.0, 10.0, 30)];
        for &(cx, cy, n) in &centres {
            for i in 0..n {
                let t = i as f64 / n as f64;
                rows.push(cx + 0.1 * (t * 6.0).sin());
                rows.push(cy + 0.1 * (t * 6.0).cos());
            }
        }
        let b = BackgroundSet::new(2, rows, None).expect("valid");
        let s = b.kmeans(3, false, 7).expect("summary");
        assert_eq!(s.len(), 3);
        let mut found: Vec<(f64, f64, f64)> = (0..3)
            .map(|c| (s.row(c)[0], s.row(c)[1], s.weights()[c]))
            .collect();
        found.sort_by(|a, b| a.2.total_cmp(&b.2));
        for ((x, y, w), &(cx, cy, n)) in found.iter().zip(&centres) {
            assert!((x - cx).abs() < 0.1 && (y - cy).abs() < 0.1, "{x} {y}");
            assert!((w - n as f64 / 60.0).abs() < 1e-12);
        }
        // Rounded centroids take values that occur in the data.
        let r = b.kmeans(3, true, 7).expect("summary");
        for c in 0..3 {
            for j in 0..2 {
                let v = r.row(c)[j];
                assert!((0..60).any(|i| b.row(i)[j] == v));
            }
        }
        // Same seed, same summary; K ≥ rows is the data itself.
        assert_eq!(b.kmeans(3, false, 7), Ok(s));
        assert_eq!(b.kmeans(60, false, 7), Ok(b.clone()));
    }
}
