//! What the monitor sees at each step: the explained state, the action, the SHAP values, and
//! what it knows around them (the explainer's background set, a reference profile).
//!
//! Signals a rule can name (`f` is any feature of the explanation, e.g. `velocity`):
//!
//! | name | meaning |
//! |---|---|
//! | `f` | raw feature value (m/s, m, m/s², …) |
//! | `norm.f` | the actor's normalized input |
//! | `shap.f` | the feature's SHAP value (action units) |
//! | `ref.f` | the reference profile's mean \|SHAP\| of `f` (rules file `reference:`) |
//! | `action` | the policy's command |
//! | `model_output`, `base_value`, `residual`, `shap_sum` | explainer output, φ0, additivity residual, Σφ |
//! | `status` | the explanation's status (0 = OK; 0 for explanations without one) |
//! | `top_feature` | index of the feature with the largest \|SHAP\| |
//! | `top_shap` | that largest \|SHAP\| |
//! | `top_flip` | condition: the top feature changed since the last step (robustness: how clearly) |
//! | `flip_margin` | `top_flip`'s robustness as a number: \|φ_new top\| − \|φ_old top\| after a flip, else −(gap to the runner-up) |
//! | `state_delta` | largest change of a normalized input since the last step |
//! | `bg_outside` | how far the normalized state lies outside the background's per-feature range (< 0 inside) |
//! | `bg_distance` | Euclidean distance (normalized) to the nearest background state |
//! | `position`, `acceleration`, `jerk`, `power` | from the vehicle state |
//! | `time`, `episode_time`, `step` | stamp (s), seconds since the episode's first record, step |

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One explained step.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Record {
    pub episode: u32,
    pub step: u32,
    /// Simulation time of the state (s).
    pub time: f64,
    /// Raw feature values, in the order of the monitor's feature names.
    pub features: Vec<f64>,
    /// The actor's normalized inputs, same order.
    pub normalized: Vec<f64>,
    /// SHAP values, same order.
    pub shap: Vec<f64>,
    pub base_value: f64,
    pub model_output: f64,
    /// The action the policy sent.
    pub action: f64,
    pub residual: f64,
    /// The explanation's status code (0 = OK), when the explanation carries one.
    pub status: Option<u8>,
    pub position: f64,
    pub acceleration: f64,
    pub jerk: f64,
    pub power: f64,
}

impl Record {
    /// `Err` names the first problem: lengths that differ from `n` features, a non-finite value.
    pub fn check(&self, n: usize) -> Result<(), RecordError> {
        for (what, v) in [
            ("features", &self.features),
            ("normalized features", &self.normalized),
            ("SHAP values", &self.shap),
        ] {
            if v.len() != n {
                return Err(RecordError::Length {
                    step: self.step,
                    what,
                    got: v.len(),
                    n,
                });
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(RecordError::NonFiniteAt {
                    step: self.step,
                    what,
                    index: i,
                    value: v[i],
                });
            }
        }
        for (what, v) in [
            ("time", self.time),
            ("base_value", self.base_value),
            ("model_output", self.model_output),
            ("action", self.action),
            ("residual", self.residual),
            ("position", self.position),
            ("acceleration", self.acceleration),
            ("jerk", self.jerk),
            ("power", self.power),
        ] {
            if !v.is_finite() {
                return Err(RecordError::NonFinite {
                    step: self.step,
                    what,
                    value: v,
                });
            }
        }
        Ok(())
    }
}

/// A record the monitor cannot evaluate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordError {
    #[error("step {step}: {got} {what} for {n} features")]
    Length {
        step: u32,
        what: &'static str,
        got: usize,
        n: usize,
    },
    #[error("step {step}: {what}[{index}] is {value}")]
    NonFiniteAt {
        step: u32,
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("step {step}: {what} is {value}")]
    NonFinite {
        step: u32,
        what: &'static str,
        value: f64,
    },
    #[error("episode {episode}: step {step} (t = {time} s) after step {prev_step} (t = {prev_time} s): records must come in step order")]
    OutOfOrder {
        episode: u32,
        step: u32,
        time: f64,
        prev_step: u32,
        prev_time: f64,
    },
}

/// A background set that is not a non-empty, finite `[K, n]` matrix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackgroundError {
    #[error("background: {values} values do not make rows of {n}")]
    Shape { values: usize, n: usize },
    #[error("background: non-finite value")]
    NonFinite,
}

/// The explainer's background set in the actor's normalized input space.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    n: usize,
    rows: Vec<f64>,
    min: Vec<f64>,
    max: Vec<f64>,
}

impl Background {
    /// `rows`: row-major, `n` values per state; at least one state, all finite.
    pub fn new(n: usize, rows: Vec<f64>) -> Result<Background, BackgroundError> {
        if n == 0 || rows.is_empty() || rows.len() % n != 0 {
            return Err(BackgroundError::Shape {
                values: rows.len(),
                n,
            });
        }
        if rows.iter().any(|x| !x.is_finite()) {
            return Err(BackgroundError::NonFinite);
        }
        let mut min = vec![f64::INFINITY; n];
        let mut max = vec![f64::NEG_INFINITY; n];
        for r in rows.chunks_exact(n) {
            for i in 0..n {
                min[i] = min[i].min(r[i]);
                max[i] = max[i].max(r[i]);
            }
        }
        Ok(Background { n, rows, min, max })
    }

    pub fn n_features(&self) -> usize {
        self.n
    }

    pub fn len(&self) -> usize {
        self.rows.len() / self.n
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Largest per-feature excess of `x` beyond the background's range (negative inside).
    pub fn outside(&self, x: &[f64]) -> f64 {
        x.iter()
            .zip(self.min.iter().zip(&self.max))
            .map(|(&v, (&lo, &hi))| (v - hi).max(lo - v))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Euclidean distance from `x` to the nearest background state.
    pub fn nearest(&self, x: &[f64]) -> f64 {
        self.rows
            .chunks_exact(self.n)
            .map(|r| r.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>())
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    }
}

/// Mean |SHAP| per feature over a recorded run: the reference a drift rule compares with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Where it was taken from (a bag path).
    pub source: String,
    pub model_id: String,
    pub method: String,
    /// Records averaged.
    pub steps: usize,
    pub mean_abs_shap: BTreeMap<String, f64>,
}

impl Profile {
    /// The profile of `records` (features named by `names`).
    pub fn from_records(
        records: &[Record],
        names: &[String],
        source: &str,
        model_id: &str,
        method: &str,
    ) -> Profile {
        let mut sums = vec![0.0; names.len()];
        for r in records {
            for (s, v) in sums.iter_mut().zip(&r.shap) {
                *s += v.abs();
            }
        }
        let n = records.len().max(1) as f64;
        Profile {
            source: source.to_string(),
            model_id: model_id.to_string(),
            method: method.to_string(),
            steps: records.len(),
            mean_abs_shap: names
                .iter()
                .cloned()
                .zip(sums.into_iter().map(|s| s / n))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn background_coverage() {
        let b = Background::new(2, vec![0.0, 0.0, 1.0, 0.5]).unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b.outside(&[0.5, 0.25]), -0.25);
        assert!((b.outside(&[1.2, 0.25]) - 0.2).abs() < 1e-12);
        assert!((b.nearest(&[1.0, 0.0]) - 0.5).abs() < 1e-12);
        assert!(Background::new(2, vec![0.0]).is_err());
    }

    #[test]
    fn record_check_names_the_problem() {
        let mut r = Record {
            features: vec![1.0, 2.0],
            normalized: vec![0.1, 0.2],
            shap: vec![0.0, f64::NAN],
            ..Default::default()
        };
        assert!(r
            .check(2)
            .unwrap_err()
            .to_string()
            .contains("SHAP values[1]"));
        r.shap[1] = 0.0;
        assert!(r.check(2).is_ok());
        assert!(r.check(3).is_err());
    }
}
