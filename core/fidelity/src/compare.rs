//! The fidelity table: one method's SHAP values against a reference's (normally exact) on the
//! same states, background and model.
//!
//! Per feature: mean and max `|φ − φ_ref|`, mean `|φ_ref|`, sign agreement. Over all: the same
//! pooled, the share of states whose most important feature (largest `|φ|`) agrees, the mean
//! Spearman correlation of the `|φ|` rankings, and the states with the largest gap.
//!
//! Sign agreement counts only the values the reference calls significant (`|φ_ref| ≥`
//! [`SIGN_EPS`]): a sign of a value that is zero up to rounding means nothing.

use rlshap_shap::Explanation;
use serde::Serialize;

/// Reference values below this are not counted in sign agreement.
pub const SIGN_EPS: f64 = 0.01;

/// One feature's row of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureFidelity {
    pub name: String,
    pub mean_abs_diff: f64,
    pub max_abs_diff: f64,
    /// The state (index into the compared slices) where `max_abs_diff` occurs.
    pub max_state: usize,
    pub mean_abs_ref: f64,
    /// Share of significant reference values whose sign the method shares (1 when none).
    pub sign_agreement: f64,
    /// Number of significant reference values.
    pub significant: usize,
}

/// A state with a large gap.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstState {
    pub index: usize,
    /// `max_i |φ_i − φ_ref,i|` at this state.
    pub max_abs_diff: f64,
    /// The feature of that maximum.
    pub feature: String,
    pub phi: Vec<f64>,
    pub phi_ref: Vec<f64>,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fidelity {
    pub n_states: usize,
    pub features: Vec<FeatureFidelity>,
    /// Over all states and features.
    pub mean_abs_diff: f64,
    pub max_abs_diff: f64,
    pub mean_abs_ref: f64,
    /// Share of states whose largest-|φ| feature is the reference's.
    pub top1_agreement: f64,
    /// Mean over states of Spearman's correlation between the `|φ|` and `|φ_ref|` rankings
    /// (ties get their mean rank; a state where either ranking is constant counts 1 when both
    /// are, else 0).
    pub rank_correlation: f64,
    /// Pooled sign agreement over significant reference values.
    pub sign_agreement: f64,
    /// Largest `|φ0 + Σφ − f(x)|` of the method.
    pub max_residual: f64,
    /// Largest difference of base values and of `f(x)` between the two (should be ≈ 0).
    pub max_base_diff: f64,
    pub max_fx_diff: f64,
    /// The states with the largest `max_i |Δφ_i|`, largest first.
    pub worst: Vec<WorstState>,
}

/// Compares `method` against `reference`, state by state (same order, same features).
/// `worst` states are listed. Errors on different lengths or feature counts.
pub fn compare(
    names: &[String],
    reference: &[Explanation],
    method: &[Explanation],
    worst: usize,
) -> Result<Fidelity, String> {
    let m = names.len();
    if reference.len() != method.len() {
        return Err(format!(
            "{} reference explanations but {} to compare",
            reference.len(),
            method.len()
        ));
    }
    if reference.is_empty() {
        return Err("no states to compare".into());
    }
    if let Some(i) =
        (0..reference.len()).find(|&i| reference[i].phi.len() != m || method[i].phi.len() != m)
    {
        return Err(format!(
            "state {i}: explanations with {} and {} values for {m} features",
            reference[i].phi.len(),
            method[i].phi.len()
        ));
    }
    let n = reference.len();
    let mut feats: Vec<FeatureFidelity> = names
        .iter()
        .map(|name| FeatureFidelity {
            name: name.clone(),
            mean_abs_diff: 0.0,
            max_abs_diff: 0.0,
            max_state: 0,
            mean_abs_ref: 0.0,
            sign_agreement: 0.0,
            significant: 0,
        })
        .collect();
    let mut agree = vec![0usize; m];
    let (mut top1, mut rank_sum) = (0usize, 0.0);
    let (mut max_residual, mut max_base_diff, mut max_fx_diff) = (0.0f64, 0.0f64, 0.0f64);
    let mut per_state: Vec<(usize, f64, usize)> = Vec::with_capacity(n);
    for (s, (r, e)) in reference.iter().zip(method).enumerate() {
        let mut worst_here = (0.0, 0usize);
        for i in 0..m {
            let d = (e.phi[i] - r.phi[i]).abs();
            let f = &mut feats[i];
            f.mean_abs_diff += d;
            f.mean_abs_ref += r.phi[i].abs();
            if d > f.max_abs_diff {
                f.max_abs_diff = d;
                f.max_state = s;
            }
            if d > worst_here.0 {
                worst_here = (d, i);
            }
            if r.phi[i].abs() >= SIGN_EPS {
                f.significant += 1;
                if e.phi[i].signum() == r.phi[i].signum() {
                    agree[i] += 1;
                }
            }
        }
        per_state.push((s, worst_here.0, worst_here.1));
        if argmax_abs(&e.phi) == argmax_abs(&r.phi) {
            top1 += 1;
        }
        rank_sum += spearman_abs(&e.phi, &r.phi);
        max_residual = max_residual.max(e.residual().abs());
        max_base_diff = max_base_diff.max((e.base_value - r.base_value).abs());
        max_fx_diff = max_fx_diff.max((e.fx - r.fx).abs());
    }
    let (mut sum_d, mut sum_ref, mut max_d, mut sig, mut agreed) = (0.0, 0.0, 0.0f64, 0, 0);
    for (f, a) in feats.iter_mut().zip(&agree) {
        sum_d += f.mean_abs_diff;
        sum_ref += f.mean_abs_ref;
        max_d = max_d.max(f.max_abs_diff);
        sig += f.significant;
        agreed += a;
        f.mean_abs_diff /= n as f64;
        f.mean_abs_ref /= n as f64;
        f.sign_agreement = share(*a, f.significant);
    }
    per_state.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let worst = per_state
        .iter()
        .take(worst)
        .map(|&(s, d, i)| WorstState {
            index: s,
            max_abs_diff: d,
            feature: names[i].clone(),
            phi: method[s].phi.clone(),
            phi_ref: reference[s].phi.clone(),
        })
        .collect();
    Ok(Fidelity {
        n_states: n,
        features: feats,
        mean_abs_diff: sum_d / (n * m) as f64,
        max_abs_diff: max_d,
        mean_abs_ref: sum_ref / (n * m) as f64,
        top1_agreement: top1 as f64 / n as f64,
        rank_correlation: rank_sum / n as f64,
        sign_agreement: share(agreed, sig),
        max_residual,
        max_base_diff,
        max_fx_diff,
        worst,
    })
}

fn share(a: usize, n: usize) -> f64 {
    if n == 0 {
        1.0
    } else {
        a as f64 / n as f64
    }
}

/// Index of the largest `|v_i|` (the first of equal ones).
pub fn argmax_abs(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if x.abs() > v[best].abs() {
            best = i;
        }
    }
    best
}

/// Ranks of `v` (0-based, ties get their mean rank).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0;
        for &k in &idx[i..=j] {
            r[k] = mean;
        }
        i = j + 1;
    }
    r
}

/// Spearman's correlation of the `|a|` and `|b|` rankings.
pub fn spearman_abs(a: &[f64], b: &[f64]) -> f64 {
    let ra = ranks(&a.iter().map(|x| x.abs()).collect::<Vec<_>>());
    let rb = ranks(&b.iter().map(|x| x.abs()).collect::<Vec<_>>());
    let n = ra.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    match (saa > 0.0, sbb > 0.0) {
        (true, true) => sab / (saa * sbb).sqrt(),
        (false, false) => 1.0,
        _ => 0.0,
    }
}

impl Fidelity {
    /// The table as text (one line per feature, then the totals and the worst states).
    pub fn to_text(&self, method: &str, reference: &str) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{method} against {reference}, {} states (|Δφ| = |φ_{method} − φ_{reference}|)",
            self.n_states
        );
        let w = self
            .features
            .iter()
            .map(|f| f.name.len())
            .max()
            .unwrap_or(7)
            .max(7);
        let _ = writeln!(
            s,
            "{:<w$} {:>10} {:>10} {:>7} {:>10} {:>8}",
            "feature", "mean |Δφ|", "max |Δφ|", "state", "mean |φref|", "sign ok"
        );
        for f in &self.features {
            let _ = writeln!(
                s,
                "{:<w$} {:>10.4} {:>10.4} {:>7} {:>10.4} {:>7.1}%",
                f.name,
                f.mean_abs_diff,
                f.max_abs_diff,
                f.max_state,
                f.mean_abs_ref,
                100.0 * f.sign_agreement
            );
        }
        let _ = writeln!(
            s,
            "{:<w$} {:>10.4} {:>10.4} {:>7} {:>10.4} {:>7.1}%",
            "all",
            self.mean_abs_diff,
            self.max_abs_diff,
            "",
            self.mean_abs_ref,
            100.0 * self.sign_agreement
        );
        let _ = writeln!(
            s,
            "top feature agrees in {:.1} % of the states; mean Spearman correlation of the |φ| rankings {:.3}; \
             max |residual| {:.2e}; max |Δ base| {:.2e}, max |Δ f(x)| {:.2e}",
            100.0 * self.top1_agreement,
            self.rank_correlation,
            self.max_residual,
            self.max_base_diff,
            self.max_fx_diff
        );
        for ws in &self.worst {
            let fmt = |v: &[f64]| {
                v.iter()
                    .map(|x| format!("{x:+.3}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            let _ = writeln!(
                s,
                "worst: state {} max |Δφ| {:.4} ({}); φ = [{}], φ_ref = [{}]",
                ws.index,
                ws.max_abs_diff,
                ws.feature,
                fmt(&ws.phi),
                fmt(&ws.phi_ref)
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ex(phi: &[f64]) -> Explanation {
        Explanation {
            base_value: 0.0,
            fx: phi.iter().sum(),
            phi: phi.to_vec(),
        }
    }

    #[test]
    fn spearman_of_same_and_reversed_orders() {
        assert!((spearman_abs(&[1.0, -2.0, 3.0], &[0.1, 0.2, -0.3]) - 1.0).abs() < 1e-12);
        assert!((spearman_abs(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert_eq!(spearman_abs(&[0.0, 0.0], &[0.0, 0.0]), 1.0);
    }

    #[test]
    fn ranks_share_ties() {
        assert_eq!(ranks(&[2.0, 1.0, 2.0]), vec![1.5, 0.0, 1.5]);
    }

    #[test]
    fn mismatched_inputs_are_errors() {
        let names = vec!["a".to_string()];
        assert!(compare(&names, &[ex(&[1.0])], &[], 1).is_err());
        assert!(compare(&names, &[], &[], 1).is_err());
        assert!(compare(&names, &[ex(&[1.0, 2.0])], &[ex(&[1.0, 2.0])], 1).is_err());
    }
}
