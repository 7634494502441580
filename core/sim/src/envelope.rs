//! The plausibility gate for a policy's inputs: which raw feature values the vehicle and its
//! sensor can produce at all (the physical envelope), and which lie inside the range a model
//! was trained on. A policy acts on a state inside the envelope (warning when it lies outside
//! the training range) and refuses one outside it.
//!
//! The envelope of a feature is the intersection of
//! - absolute physics: speed ≥ −[`SPEED_TOLERANCE`]; speed limits > 0; distances within
//!   [0, horizon] (± [`DISTANCE_TOLERANCE`]) for a finite, positive horizon;
//!   acceleration within the vehicle's acceleration tables ([`AccelTables`]);
//!   energy factor ≥ 0;
//! - the model's training bounds widened by [`TRAINING_MARGIN`] of their width on each side
//!   (the actor extrapolates a little, not arbitrarily: a velocity of 1e308 m/s is refused
//!   even though it is "≥ 0").
//!
//! Consecutive states are checked for jumps by [`StepTracker`]: a new episode that does not
//! start at step 0, or a step that is not the next one, is accepted (restarts happen) and
//! counted.

use crate::{AccelTables, Feature};

/// A speed may be this far below zero (m/s): rounding in a foreign simulator.
pub const SPEED_TOLERANCE: f64 = 0.01;
/// A preview distance may be this far outside [0, horizon] (m).
pub const DISTANCE_TOLERANCE: f64 = 1e-6;
/// An acceleration may exceed the vehicle's tables by this much (m/s²).
pub const ACCELERATION_TOLERANCE: f64 = 1e-6;
/// The training bounds are widened by this fraction of their width on each side.
pub const TRAINING_MARGIN: f64 = 0.25;

/// One feature value and the range it was checked against.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// The feature's name, or `horizon` for the preview's range.
    pub name: &'static str,
    pub unit: &'static str,
    pub value: f64,
    /// The range the value should lie in.
    pub lo: f64,
    pub hi: f64,
}

/// A value as a short number: `41.2`, `-1e308`, `5e-324` (Rust's `{}` would print all 309
/// digits of 1e308); parses back to the same `f64`.
pub fn short(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e6).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {}", self.name, short(self.value))?;
        if !self.unit.is_empty() && self.unit != "-" {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// The result of checking one state.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Inside the training range.
    Nominal,
    /// Plausible, but these features lie outside the training range: act, and say so.
    OutsideTraining(Vec<Finding>),
    /// Physically impossible (or non-finite): do not act on it.
    Implausible(Finding),
}

impl Verdict {
    /// The one-line reason for a non-nominal verdict, e.g.
    /// "outside the training range: velocity = 41.2 m/s".
    pub fn describe(&self) -> Option<String> {
        match self {
            Verdict::Nominal => None,
            Verdict::OutsideTraining(f) => Some(format!(
                "outside the training range: {}",
                f.iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
            Verdict::Implausible(f) => Some(format!(
                "implausible input: {f} (plausible: {} to {})",
                short(f.lo),
                short(f.hi)
            )),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Limits {
    feature: Feature,
    /// The envelope (physics ∩ widened training bounds), before the horizon is known.
    lo: f64,
    hi: f64,
    /// The training bounds.
    train_lo: f64,
    train_hi: f64,
}

/// The envelope for one model's features.
#[derive(Debug, Clone)]
pub struct Envelope {
    limits: Vec<Limits>,
}

/// Why an envelope cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvelopeError {
    #[error("{features} features but {bounds} training bounds")]
    Length { features: usize, bounds: usize },
    #[error("feature '{feature}': training bounds [{lo}, {hi}] must be finite with min < max")]
    Bounds {
        feature: &'static str,
        lo: f64,
        hi: f64,
    },
}

/// The physical range of a feature (without the horizon, which comes with each preview).
fn physics(f: Feature, tables: &AccelTables) -> (f64, f64) {
    match f {
        Feature::Velocity => (-SPEED_TOLERANCE, f64::INFINITY),
        // "> 0": from the smallest positive (subnormal) value on; zero is not a speed limit.
        Feature::CurrentSpeedLimit | Feature::FutureSpeedLimit1 | Feature::FutureSpeedLimit2 => {
            (f64::from_bits(1), f64::INFINITY)
        }
        Feature::FutureDistance1 | Feature::FutureDistance2 => (-DISTANCE_TOLERANCE, f64::INFINITY),
        Feature::PrevAcceleration => {
            let lo = tables
                .a_min
                .iter()
                .chain(&tables.a_zero)
                .chain(&tables.a_max)
                .fold(0.0f64, |m, &a| m.min(a));
            let hi = tables
                .a_max
                .iter()
                .chain(&tables.a_zero)
                .fold(0.0f64, |m, &a| m.max(a));
            (lo - ACCELERATION_TOLERANCE, hi + ACCELERATION_TOLERANCE)
        }
        Feature::EnergyFactor => (0.0, f64::INFINITY),
    }
}

impl Envelope {
    /// The envelope for `features` with training bounds `train_min`/`train_max` (the model's
    /// metadata, raw units) and the vehicle's acceleration `tables`.
    pub fn new(
        features: &[Feature],
        train_min: &[f64],
        train_max: &[f64],
        tables: &AccelTables,
    ) -> Result<Envelope, EnvelopeError> {
        if train_min.len() != features.len() || train_max.len() != features.len() {
            return Err(EnvelopeError::Length {
                features: features.len(),
                bounds: train_min.len().min(train_max.len()),
            });
        }
        let limits = features
            .iter()
            .zip(train_min.iter().zip(train_max))
            .map(|(&feature, (&train_lo, &train_hi))| {
                if !(train_lo.is_finite() && train_hi.is_finite() && train_lo < train_hi) {
                    return Err(EnvelopeError::Bounds {
                        feature: feature.name(),
                        lo: train_lo,
                        hi: train_hi,
                    });
                }
                let (p_lo, p_hi) = physics(feature, tables);
                let w = (train_hi - train_lo) * TRAINING_MARGIN;
                Ok(Limits {
                    feature,
                    lo: p_lo.max(train_lo - w),
                    hi: p_hi.min(train_hi + w),
                    train_lo,
                    train_hi,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Envelope { limits })
    }

    /// The envelope of the vehicle simulator's own features (their normalization bounds as
    /// the training range).
    pub fn for_simulator(features: &[Feature]) -> Envelope {
        let lo: Vec<f64> = features.iter().map(|f| f.bounds().0).collect();
        let hi: Vec<f64> = features.iter().map(|f| f.bounds().1).collect();
        match Envelope::new(features, &lo, &hi, &AccelTables::bmw_i3()) {
            Ok(e) => e,
            // The simulator's bounds are finite constants with min < max.
            Err(_) => Envelope { limits: Vec::new() },
        }
    }

    /// The plausible range `(lo, hi)` of feature `i` for a preview `horizon`.
    pub fn range(&self, i: usize, horizon: f64) -> Option<(f64, f64)> {
        let l = self.limits.get(i)?;
        Some(match l.feature {
            Feature::FutureDistance1 | Feature::FutureDistance2 => {
                (l.lo, l.hi.min(horizon + DISTANCE_TOLERANCE))
            }
            _ => (l.lo, l.hi),
        })
    }

    /// Checks the raw feature values `raw` (in the envelope's feature order) of a state whose
    /// preview sensor has range `horizon` (m). Non-finite values are implausible.
    pub fn check(&self, raw: &[f64], horizon: f64) -> Verdict {
        let uses_distance = self.limits.iter().any(|l| {
            matches!(
                l.feature,
                Feature::FutureDistance1 | Feature::FutureDistance2
            )
        });
        if uses_distance && !(horizon.is_finite() && horizon > 0.0) {
            return Verdict::Implausible(Finding {
                name: "horizon",
                unit: "m",
                value: horizon,
                lo: f64::MIN_POSITIVE,
                hi: f64::MAX,
            });
        }
        if raw.len() != self.limits.len() {
            // A caller bug, never external input: refuse rather than guess.
            return Verdict::Implausible(Finding {
                name: "feature count",
                unit: "",
                value: raw.len() as f64,
                lo: self.limits.len() as f64,
                hi: self.limits.len() as f64,
            });
        }
        let mut outside = Vec::new();
        for (i, (l, &x)) in self.limits.iter().zip(raw).enumerate() {
            let (lo, hi) = self.range(i, horizon).unwrap_or((l.lo, l.hi));
            let finding = Finding {
                name: l.feature.name(),
                unit: l.feature.unit(),
                value: x,
                lo,
                hi,
            };
            // NaN fails both comparisons and is refused here.
            if !(x >= lo && x <= hi) {
                return Verdict::Implausible(finding);
            }
            if x < l.train_lo || x > l.train_hi {
                outside.push(Finding {
                    lo: l.train_lo,
                    hi: l.train_hi,
                    ..finding
                });
            }
        }
        if outside.is_empty() {
            Verdict::Nominal
        } else {
            Verdict::OutsideTraining(outside)
        }
    }
}

/// How one state follows the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Continuity {
    /// The first state seen, the next step, the same step again (a re-send), or step 0 of the
    /// next episode.
    Expected,
    /// Another episode, or a step that is neither the next nor the same: accepted, counted.
    Jump,
}

/// Follows `(episode, step)` of consecutive states and counts jumps.
#[derive(Debug, Clone, Default)]
pub struct StepTracker {
    last: Option<(u32, u32)>,
    /// Jumps so far.
    pub jumps: u64,
}

impl StepTracker {
    /// Records a state; returns how it follows the previous one.
    pub fn observe(&mut self, episode: u32, step: u32) -> Continuity {
        let c = match self.last {
            None => Continuity::Expected,
            Some((e, s)) if e == episode && (step == s || Some(step) == s.checked_add(1)) => {
                Continuity::Expected
            }
            Some((e, _)) if Some(episode) == e.checked_add(1) && step == 0 => Continuity::Expected,
            Some(_) => Continuity::Jump,
        };
        if c == Continuity::Jump {
            self.jumps += 1;
        }
        self.last = Some((episode, step));
        c
    }

    /// The previous state's `(episode, step)`.
    pub fn last(&self) -> Option<(u32, u32)> {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ACTOR_FEATURES;

    fn env() -> Envelope {
        Envelope::for_simulator(&ACTOR_FEATURES)
    }

    /// velocity, prev_acc, limit, limit1, limit2, dist1, dist2
    fn state() -> [f64; 7] {
        [10.0, 0.5, 13.9, 13.9, 22.2, 80.0, 150.0]
    }

    fn with(i: usize, x: f64) -> [f64; 7] {
        let mut s = state();
        s[i] = x;
        s
    }

    fn implausible(v: Verdict) -> Finding {
        match v {
            Verdict::Implausible(f) => f,
            other => panic!("expected implausible, got {other:?}"),
        }
    }

    #[test]
    fn ordinary_states_are_nominal() {
        let e = env();
        assert_eq!(e.check(&state(), 150.0), Verdict::Nominal);
        // Standing still, also as negative zero or a subnormal speed; distance = horizon.
        for v in [0.0, -0.0, 5e-324, f64::MIN_POSITIVE] {
            assert_eq!(e.check(&with(0, v), 150.0), Verdict::Nominal, "{v}");
        }
        assert_eq!(e.check(&with(6, 150.0), 150.0), Verdict::Nominal);
    }

    #[test]
    fn the_issue_s_impossible_states_are_refused_naming_the_feature() {
        let e = env();
        let cases: [(usize, f64, &str); 9] = [
            (0, -1e308, "velocity"),
            (0, -1.0, "velocity"),
            (0, 1e308, "velocity"),
            (1, 1e308, "prev_acceleration"),
            (1, -3.5, "prev_acceleration"),
            (2, -5.0, "current_speed_limit"),
            (3, 1e300, "future_speed_limit_1"),
            (5, -150.0, "future_distance_1"),
            (2, 0.0, "current_speed_limit"),
        ];
        for (i, x, name) in cases {
            let f = implausible(e.check(&with(i, x), 150.0));
            assert_eq!((f.name, f.value.to_bits()), (name, x.to_bits()));
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for (i, f) in ACTOR_FEATURES.iter().enumerate() {
                assert_eq!(implausible(e.check(&with(i, x), 150.0)).name, f.name());
            }
        }
        // A distance beyond the preview's horizon; a broken horizon.
        assert_eq!(
            implausible(e.check(&with(5, 120.0), 100.0)).name,
            "future_distance_1"
        );
        for h in [0.0, -150.0, f64::NAN, f64::INFINITY] {
            assert_eq!(implausible(e.check(&state(), h)).name, "horizon");
        }
        let f = implausible(e.check(&with(0, -1e308), 150.0));
        assert_eq!(f.to_string(), "velocity = -1e308 m/s");
        for x in [-1e308, 5e-324, 41.2, -0.0, 1e300, 123456.0, 1e-5] {
            assert_eq!(
                short(x).parse::<f64>().unwrap().to_bits(),
                x.to_bits(),
                "{x}"
            );
        }
        let msg = Verdict::Implausible(f).describe().unwrap();
        assert!(msg.contains("implausible input: velocity"), "{msg}");
    }

    #[test]
    fn outside_training_but_plausible_is_reported_not_refused() {
        let e = env();
        let v = e.check(&with(0, 41.2), 150.0);
        assert_eq!(
            v.describe().unwrap(),
            "outside the training range: velocity = 41.2 m/s"
        );
        // The margin: a quarter of the training width (37 m/s) above the maximum.
        assert!(matches!(
            e.check(&with(0, 37.0 + 9.25), 150.0),
            Verdict::OutsideTraining(_)
        ));
        assert!(matches!(
            e.check(&with(0, 37.0 + 9.26), 150.0),
            Verdict::Implausible(_)
        ));
        // A longer-range sensor: distances within its horizon but beyond the training's 150 m.
        let mut s = state();
        s[5] = 180.0;
        s[6] = 180.0;
        match e.check(&s, 180.0) {
            Verdict::OutsideTraining(f) => assert_eq!(f.len(), 2),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn acceleration_envelope_comes_from_the_vehicle_tables() {
        let e = env();
        let (lo, hi) = e.range(1, 150.0).unwrap();
        assert!(
            (lo + 3.0).abs() < 1e-5 && (hi - 3.0).abs() < 1e-5,
            "{lo} {hi}"
        );
    }

    #[test]
    fn bad_training_bounds_are_an_error() {
        let t = AccelTables::bmw_i3();
        let f = [Feature::Velocity];
        assert!(Envelope::new(&f, &[0.0], &[0.0], &t).is_err());
        assert!(Envelope::new(&f, &[f64::NAN], &[1.0], &t).is_err());
        assert!(Envelope::new(&f, &[0.0, 1.0], &[1.0], &t).is_err());
        assert!(Envelope::new(&f, &[0.0], &[37.0], &t).is_ok());
    }

    #[test]
    fn jumps_are_counted_resends_and_new_episodes_are_not() {
        let mut t = StepTracker::default();
        let seq = [
            ((0, 0), Continuity::Expected),
            ((0, 1), Continuity::Expected),
            ((0, 1), Continuity::Expected), // re-sent
            ((0, 2), Continuity::Expected),
            ((1, 0), Continuity::Expected), // next episode
            ((1, 5), Continuity::Jump),     // far step
            ((1, 4), Continuity::Jump),     // out of order
            ((7, 0), Continuity::Jump),     // another episode
            ((0, 0), Continuity::Jump),     // a restart
            ((0, u32::MAX), Continuity::Jump),
            ((0, 0), Continuity::Jump),
        ];
        for ((e, s), want) in seq {
            assert_eq!(t.observe(e, s), want, "{e}/{s}");
        }
        assert_eq!(t.jumps, 6);
        assert_eq!(t.last(), Some((0, 0)));
    }
}
