//! Per-feature numbers of a route's explanations: the paper's findings as numbers.

use crate::route::FeatureInfo;
use crate::{PlotError, Route};
use serde::Serialize;
use std::fmt;

/// The statistics of one feature over the explained steps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureSummary {
    pub name: String,
    pub label: String,
    pub unit: String,
    /// Mean |SHAP| (action units): the feature's overall importance.
    pub mean_abs_shap: f64,
    /// Mean signed SHAP value: its average push (positive: towards accelerating).
    pub mean_shap: f64,
    /// Pearson correlation of the SHAP value with the raw feature value. `None` when either
    /// is constant over the explained steps (the correlation is undefined there), or with
    /// fewer than two explained steps.
    pub correlation: Option<f64>,
    /// Share of explained steps in which this feature has the largest |SHAP| of all (steps
    /// whose SHAP values are all zero count for no feature; exact ties go to the first).
    pub dominance: f64,
    /// The feature has the same value in every explained step (like `energy_factor`).
    pub constant: bool,
}

/// The statistics of a route's explanations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub method: String,
    pub model_id: String,
    pub steps: usize,
    pub explained: usize,
    /// Mean base value `E[f(z)]`.
    pub mean_base_value: f64,
    /// Mean |base value + Σ SHAP − model output| (0 for additive methods).
    pub mean_abs_residual: f64,
    /// Largest |model output − policy action| (the explainer's and the policy's evaluation of
    /// the actor should agree).
    pub max_abs_output_vs_action: f64,
    pub features: Vec<FeatureSummary>,
}

/// Relative spread below which a series counts as constant for the correlation.
const CONSTANT_REL_STD: f64 = 1e-12;

fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len();
    if n < 2 || n != y.len() {
        return None;
    }
    let nf = n as f64;
    let mx = x.iter().sum::<f64>() / nf;
    let my = y.iter().sum::<f64>() / nf;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (&a, &b) in x.iter().zip(y) {
        let (dx, dy) = (a - mx, b - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    let flat = |ss: f64, m: f64| (ss / nf).sqrt() <= CONSTANT_REL_STD * m.abs().max(1.0);
    if flat(sxx, mx) || flat(syy, my) {
        return None;
    }
    let r = sxy / (sxx.sqrt() * syy.sqrt());
    r.is_finite().then(|| r.clamp(-1.0, 1.0))
}

/// The per-feature statistics of `route` over its explained steps.
pub fn summary(route: &Route) -> Result<Summary, PlotError> {
    route.validate_explained()?;
    let m = route.feature_names.len();
    let ex: Vec<_> = route
        .steps
        .iter()
        .filter_map(|s| s.explanation.as_ref().map(|e| (s, e)))
        .collect();
    let n = ex.len() as f64;
    let mut dominant = vec![0usize; m];
    for (_, e) in &ex {
        let mut best: Option<(usize, f64)> = None;
        for (i, phi) in e.shap.iter().enumerate() {
            let a = phi.abs();
            if a > 0.0 && best.is_none_or(|(_, b)| a > b) {
                best = Some((i, a));
            }
        }
        if let Some((i, _)) = best {
            dominant[i] += 1;
        }
    }
    let features = route
        .features()
        .into_iter()
        .enumerate()
        .map(|(i, FeatureInfo { name, label, unit })| {
            let phi: Vec<f64> = ex.iter().map(|(_, e)| e.shap[i]).collect();
            let val: Vec<f64> = ex.iter().map(|(_, e)| e.feature_values[i]).collect();
            FeatureSummary {
                name,
                label,
                unit,
                mean_abs_shap: phi.iter().map(|p| p.abs()).sum::<f64>() / n,
                mean_shap: phi.iter().sum::<f64>() / n,
                correlation: pearson(&phi, &val),
                dominance: dominant[i] as f64 / n,
                constant: route.is_constant(i),
            }
        })
        .collect();
    Ok(Summary {
        method: route.method.clone(),
        model_id: route.model_id.clone(),
        steps: route.steps.len(),
        explained: ex.len(),
        mean_base_value: ex.iter().map(|(_, e)| e.base_value).sum::<f64>() / n,
        mean_abs_residual: ex
            .iter()
            .map(|(_, e)| (e.base_value + e.shap.iter().sum::<f64>() - e.model_output).abs())
            .sum::<f64>()
            / n,
        max_abs_output_vs_action: ex
            .iter()
            .map(|(s, e)| (e.model_output - s.action).abs())
            .fold(0.0, f64::max),
        features,
    })
}

impl fmt::Display for Summary {
    /// A fixed-width text table, one row per feature.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "SHAP summary: {} of {} steps explained, method {}, model {}",
            self.explained, self.steps, self.method, self.model_id
        )?;
        writeln!(
            f,
            "base value {:.3} (mean); mean |base + sum SHAP - output| {:.1e}; max |output - action| {:.1e}",
            self.mean_base_value, self.mean_abs_residual, self.max_abs_output_vs_action
        )?;
        let labels: Vec<String> = self
            .features
            .iter()
            .map(|x| {
                if x.constant {
                    format!("{} (constant)", x.label)
                } else {
                    x.label.clone()
                }
            })
            .collect();
        let w = labels
            .iter()
            .map(|l| l.chars().count())
            .max()
            .unwrap_or(0)
            .max(7);
        writeln!(
            f,
            "{:<w$}  {:<5}  {:>11}  {:>9}  {:>12}  {:>10}",
            "feature", "unit", "mean |SHAP|", "mean SHAP", "corr(SHAP,x)", "dominant"
        )?;
        for (x, label) in self.features.iter().zip(&labels) {
            let corr = match x.correlation {
                Some(r) => format!("{r:+.2}"),
                None => "-".to_string(),
            };
            writeln!(
                f,
                "{:<w$}  {:<5}  {:>11.3}  {:>+9.3}  {:>12}  {:>8.1} %",
                label,
                x.unit,
                x.mean_abs_shap,
                x.mean_shap,
                corr,
                100.0 * x.dominance,
            )?;
        }
        writeln!(
            f,
            "corr(SHAP,x): Pearson r of the SHAP value with the raw feature value; '-' where either is constant."
        )?;
        write!(
            f,
            "dominant: share of explained steps in which the feature has the largest |SHAP|."
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RouteStep, StepExplanation};

    /// Feature 0 drives the action (SHAP = −0.5·(x − 5)), feature 1 is constant with zero
    /// SHAP, feature 2 has a small SHAP that rises with its value.
    fn route() -> Route {
        let steps = (0..11u32)
            .map(|i| {
                let x0 = f64::from(i);
                let x2 = f64::from(i % 4);
                let shap = vec![-0.5 * (x0 - 5.0), 0.0, 0.01 * x2];
                let base = 0.1;
                let out = base + shap.iter().sum::<f64>();
                RouteStep {
                    step: i,
                    time: x0 * 0.1,
                    position: x0,
                    velocity: 10.0,
                    speed_limit: 15.0,
                    action: out.clamp(-1.0, 1.0),
                    explanation: Some(StepExplanation {
                        base_value: base,
                        model_output: out,
                        shap,
                        feature_values: vec![x0, 1.0, x2],
                    }),
                }
            })
            .collect();
        Route {
            feature_names: vec!["velocity".into(), "energy_factor".into(), "other".into()],
            method: "exact".into(),
            model_id: "m".into(),
            steps,
        }
    }

    #[test]
    fn statistics() {
        let s = summary(&route()).unwrap();
        assert_eq!((s.steps, s.explained), (11, 11));
        let [v, e, o] = &s.features[..] else {
            panic!("three features")
        };
        // |−0.5 (i − 5)| for i = 0..10: 0.5·(5+4+3+2+1+0+1+2+3+4+5)/11 = 15/11.
        assert!((v.mean_abs_shap - 15.0 / 11.0).abs() < 1e-12);
        assert!(v.mean_shap.abs() < 1e-12);
        assert!((v.correlation.unwrap() + 1.0).abs() < 1e-12);
        assert!((o.correlation.unwrap() - 1.0).abs() < 1e-12);
        // Constant feature: correlation undefined (None), no share, marked.
        assert_eq!(e.correlation, None);
        assert_eq!((e.mean_abs_shap, e.dominance), (0.0, 0.0));
        assert!(e.constant && !v.constant && !o.constant);
        // Velocity dominates except at i = 5 where its SHAP is 0 and `other` has 0.01.
        assert!((v.dominance - 10.0 / 11.0).abs() < 1e-12);
        assert!((o.dominance - 1.0 / 11.0).abs() < 1e-12);
        assert!(s.mean_abs_residual < 1e-15);
        assert!((s.mean_base_value - 0.1).abs() < 1e-15);
        // Clamped actions (|out| > 1 at the ends) show up as an output/action difference.
        assert!((s.max_abs_output_vs_action - 1.6).abs() < 1e-9);
    }

    #[test]
    fn table_and_json() {
        let s = summary(&route()).unwrap();
        let t = s.to_string();
        assert!(t.contains("11 of 11 steps explained"), "{t}");
        let row = t.lines().find(|l| l.starts_with("Velocity")).unwrap();
        assert!(
            row.contains("1.364") && row.contains("-1.00") && row.contains("90.9 %"),
            "{row}"
        );
        let row = t.lines().find(|l| l.starts_with("Energy factor")).unwrap();
        assert!(row.contains("(constant)") && row.contains(" - "), "{row}");
        let j = serde_json::to_value(&s).unwrap();
        assert!(j["features"][1]["correlation"].is_null());
        assert_eq!(j["features"][0]["unit"], "m/s");
    }

    #[test]
    fn pearson_edge_cases() {
        assert_eq!(pearson(&[1.0], &[2.0]), None);
        assert_eq!(pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
        assert_eq!(pearson(&[1.0, 2.0, 3.0], &[0.0, 0.0, 0.0]), None);
        // Rounding noise on a constant SHAP value is not a correlation.
        assert_eq!(pearson(&[1.0, 2.0, 3.0], &[1e-17, 0.0, -1e-17]), None);
        let r = pearson(&[1.0, 2.0, 3.0, 4.0], &[2.0, 1.0, 4.0, 3.0]).unwrap();
        assert!((r - 0.6).abs() < 1e-12);
    }

    #[test]
    fn needs_explanations() {
        let mut r = route();
        r.steps.iter_mut().for_each(|s| s.explanation = None);
        assert_eq!(summary(&r), Err(PlotError::NoExplanations));
    }
}
