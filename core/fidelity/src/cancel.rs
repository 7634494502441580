//! DeepSHAP's cancellation warning: a per-step check that flags states where the rescale rule
//! has produced large attributions of opposite sign that cancel to the right sum (additivity
//! holds, so an additivity check cannot see it).
//!
//! Two checks, chosen by measurement (README, "Fidelity of the explanations"):
//!
//! * [`check_against`], when an amortized explainer exists for the actor and background: the
//!   estimated gap `max_i |φ_deep,i − φ_amortized,i|` above [`GAP_WARN`] (≈ 0.02 ms per step).
//!   It fired on every state where deep's true max |Δφ| > 0.5 and on none where it is < 0.05,
//!   for both actors, on the paper route and on held-out tracks.
//! * [`check`], from the explanation alone, otherwise: the *cancelled mass*
//!   `Σ|φ_i| − |Σφ_i|` (action units; 0 when all values share a sign) above
//!   [`CANCELLATION_WARN`]. At the shipped actor's state 342 of the paper route (v = 11.56 m/s,
//!   limit 11.11 m/s, prev_acceleration −3.0) DeepSHAP gives velocity +9.25 and current limit
//!   −10.08, a cancelled mass of ≈ 18.7. It is specific for the shipped actor but not for the
//!   paper's, whose exact values often cancel legitimately (98 % false alarms on its held-out
//!   tracks), so it is the fallback only.

use rlshap_shap::Explanation;

/// Cancelled mass above which a DeepSHAP explanation is flagged.
pub const CANCELLATION_WARN: f64 = 0.2;

/// Estimated gap to exact (against the amortized explainer) above which a DeepSHAP
/// explanation is flagged.
pub const GAP_WARN: f64 = 0.2;

/// `max_i |a_i − b_i|` and the first `i` where it occurs.
pub fn max_gap(a: &[f64], b: &[f64]) -> (f64, usize) {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .enumerate()
        .fold(
            (0.0, 0),
            |best, (i, d)| if d > best.0 { (d, i) } else { best },
        )
}

/// The warning when DeepSHAP's values `deep` are more than [`GAP_WARN`] from `estimate`
/// (the amortized explainer's values at the same state), or `None`.
pub fn check_against(
    deep: &Explanation,
    estimate: &Explanation,
    names: &[String],
) -> Option<String> {
    let (g, i) = max_gap(&deep.phi, &estimate.phi);
    if g.is_nan() || g <= GAP_WARN {
        return None;
    }
    let name = names.get(i).map_or("?", String::as_str);
    Some(format!(
        "DeepSHAP is {g:.3} from the amortized estimate of exact values at {name} \
         ({:+.3} against {:+.3}; > {GAP_WARN})",
        deep.phi[i], estimate.phi[i]
    ))
}

/// `Σ|φ_i| − |Σφ_i|`.
pub fn cancelled_mass(phi: &[f64]) -> f64 {
    let abs: f64 = phi.iter().map(|v| v.abs()).sum();
    let sum: f64 = phi.iter().sum();
    (abs - sum.abs()).max(0.0)
}

/// The warning for one explanation, or `None`: names the largest positive and negative values.
pub fn check(e: &Explanation, names: &[String]) -> Option<String> {
    let c = cancelled_mass(&e.phi);
    if c.is_nan() || c <= CANCELLATION_WARN {
        return None;
    }
    let pick = |pos: bool| {
        e.phi
            .iter()
            .enumerate()
            .filter(|(_, v)| if pos { **v > 0.0 } else { **v < 0.0 })
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .map(|(i, v)| format!("{} {v:+.3}", names.get(i).map_or("?", String::as_str)))
            .unwrap_or_default()
    };
    Some(format!(
        "attributions cancel: {} against {} (cancelled mass {c:.3} > {CANCELLATION_WARN}); \
         DeepSHAP is likely far from exact here",
        pick(true),
        pick(false)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mass_of_same_and_opposite_signs() {
        assert_eq!(cancelled_mass(&[0.1, 0.2, 0.0]), 0.0);
        assert!((cancelled_mass(&[1.0, -0.75, 0.1]) - 1.5).abs() < 1e-12);
        assert_eq!(cancelled_mass(&[]), 0.0);
    }
}
