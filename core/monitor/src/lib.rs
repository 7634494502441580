//! The explanation monitor: expert rules over each step's SHAP explanation, evaluated online
//! with past-time temporal operators, robustness margins and hysteresis.
//!
//! The paper's outlook is that SHAP values make it possible to check a policy against what
//! experts know — e.g. an agent that accelerates *because* its velocity is very high is
//! misbehaving. A [`RuleSet`] (YAML, see [`rules`]) states such knowledge as conditions over a
//! per-step [`Record`] (features, action, base value, SHAP values, additivity residual, status;
//! signals in [`record`]); a [`Monitor`] evaluates them record by record and reports [`Event`]s
//! when a rule fires or clears, each with its robustness margin (semantics in [`eval`]).
//! Nothing here knows about ROS: `monitor_node` feeds it live explanations, `rlshap monitor`
//! recorded ones, the validation command simulated ones, all through the same [`Monitor::step`].
//!
//! ```
//! use rlshap_monitor::{Monitor, Record, RuleSet, EventKind};
//! let rules = RuleSet::parse(
//!     "rules:\n  - id: fast_and_pushing\n    severity: ERROR\n    features: [velocity]\n    \
//!      when: historically[3](velocity > 30 and shap.velocity > 0)\n    \
//!      message: '{velocity:.1} m/s and velocity pushes up by {shap.velocity:+.2}'\n",
//!     "doc.yaml", None, &["velocity".to_string()],
//! ).unwrap();
//! let mut m = Monitor::new(&rules, &["velocity".to_string()], None).unwrap();
//! let mut fired = Vec::new();
//! for step in 0..6u32 {
//!     let v = 28.0 + f64::from(step);
//!     let r = Record { step, time: 0.1 * f64::from(step), features: vec![v],
//!                      normalized: vec![v / 37.0], shap: vec![0.2], ..Default::default() };
//!     fired.extend(m.step(&r).unwrap().iter().filter(|e| e.kind == EventKind::Fired).cloned());
//! }
//! // velocity > 30 from step 3 on; three steps in a row at step 5.
//! assert_eq!(fired.len(), 1);
//! assert_eq!(fired[0].step, 5);
//! assert_eq!(fired[0].message, "33.0 m/s and velocity pushes up by +0.20");
//! assert!((fired[0].margin - 0.2).abs() < 1e-12); // min(31−30, 32−30, 33−30, 0.2)
//! ```

pub mod eval;
pub mod expr;
pub mod record;
pub mod rules;
pub mod yaml;

pub use eval::{Event, EventKind, Monitor, RuleStats, RuleStatus};
pub use record::{Background, BackgroundError, Profile, Record, RecordError};
pub use rules::{ReferenceError, RuleError, RuleSet, Severity, DEFAULT_RULES_FILE};

#[cfg(test)]
mod tests;
