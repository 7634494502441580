//! Checking a route, choosing its state of interest and naming its features.

use crate::{PlotError, Route, RouteStep, XAxis};
use rlshap_sim::Feature;

/// The paper's state of Fig. 4: 270 m along the test route.
pub const PAPER_STATE_M: f64 = 270.0;

/// How the state of the breakdown (and the dashed line of the RL-SHAP diagram) is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StateSelector {
    /// The first explained step at or past this position (m); an error outside the route.
    At(f64),
    /// The step with this step number (the messages' `step`); it must be explained.
    Step(u32),
}

/// Display name and unit of a feature.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FeatureInfo {
    /// The route's name (`velocity`).
    pub name: String,
    /// The paper's Table 1 wording (`Velocity`), or the name for unknown features.
    pub label: String,
    /// Unit of the raw value (`m/s`); empty when unknown.
    pub unit: String,
}

impl FeatureInfo {
    pub fn of(name: &str) -> FeatureInfo {
        match Feature::from_name(name) {
            Some(f) => FeatureInfo {
                name: name.to_string(),
                label: f.label().to_string(),
                unit: f.unit().to_string(),
            },
            None => FeatureInfo {
                name: name.to_string(),
                label: name.to_string(),
                unit: String::new(),
            },
        }
    }

    /// `Velocity [m/s]`, or the label alone without a unit.
    pub fn with_unit(&self) -> String {
        if self.unit.is_empty() || self.unit == "-" {
            self.label.clone()
        } else {
            format!("{} [{}]", self.label, self.unit)
        }
    }
}

fn finite(step: u32, field: &str, value: f64) -> Result<(), PlotError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(PlotError::NonFinite {
            step,
            field: field.to_string(),
            value,
        })
    }
}

impl RouteStep {
    /// The x coordinate of this step.
    pub fn x(&self, axis: XAxis) -> f64 {
        match axis {
            XAxis::Position => self.position,
            XAxis::Time => self.time,
            XAxis::Step => f64::from(self.step),
        }
    }
}

impl Route {
    /// Display names and units of the features.
    pub fn features(&self) -> Vec<FeatureInfo> {
        self.feature_names
            .iter()
            .map(|n| FeatureInfo::of(n))
            .collect()
    }

    /// Number of steps with an explanation.
    pub fn explained(&self) -> usize {
        self.steps
            .iter()
            .filter(|s| s.explanation.is_some())
            .count()
    }

    /// Checks that the route can be drawn: steps exist, every explanation has one value per
    /// feature and every number is finite (except the speed limit: NaN means unknown and leaves
    /// a gap in its curve).
    pub fn validate(&self) -> Result<(), PlotError> {
        if self.steps.is_empty() {
            return Err(PlotError::EmptyRoute);
        }
        let n = self.feature_names.len();
        for s in &self.steps {
            finite(s.step, "time", s.time)?;
            finite(s.step, "position", s.position)?;
            finite(s.step, "velocity", s.velocity)?;
            finite(s.step, "action", s.action)?;
            let Some(e) = &s.explanation else { continue };
            for (what, v) in [("shap", &e.shap), ("feature_values", &e.feature_values)] {
                if v.len() != n {
                    return Err(PlotError::FeatureCount {
                        step: s.step,
                        what,
                        got: v.len(),
                        expected: n,
                    });
                }
            }
            finite(s.step, "base_value", e.base_value)?;
            finite(s.step, "model_output", e.model_output)?;
            for (name, (&phi, &x)) in self
                .feature_names
                .iter()
                .zip(e.shap.iter().zip(&e.feature_values))
            {
                finite(s.step, &format!("shap of {name}"), phi)?;
                finite(s.step, &format!("value of {name}"), x)?;
            }
        }
        Ok(())
    }

    /// [`Route::validate`], and at least one step is explained.
    pub fn validate_explained(&self) -> Result<(), PlotError> {
        if self.steps.is_empty() {
            return Err(PlotError::EmptyRoute);
        }
        if self.explained() == 0 {
            return Err(PlotError::NoExplanations);
        }
        self.validate()
    }

    /// The index into [`Route::steps`] of the chosen state; it is always an explained step.
    pub fn select(&self, sel: StateSelector) -> Result<usize, PlotError> {
        self.validate_explained()?;
        match sel {
            StateSelector::At(at) => {
                let (start, end) = self.steps.iter().fold((f64::MAX, f64::MIN), |(a, b), s| {
                    (a.min(s.position), b.max(s.position))
                });
                // Written so that NaN is outside too.
                if !(at >= start && at <= end) {
                    return Err(PlotError::OutsideRoute { at, start, end });
                }
                self.steps
                    .iter()
                    .position(|s| s.position >= at && s.explanation.is_some())
                    .ok_or_else(|| PlotError::NoExplainedStepPast {
                        at,
                        last: self
                            .steps
                            .iter()
                            .rev()
                            .find(|s| s.explanation.is_some())
                            .map_or(start, |s| s.position),
                    })
            }
            StateSelector::Step(step) => {
                let i = self
                    .steps
                    .iter()
                    .position(|s| s.step == step)
                    .ok_or_else(|| PlotError::NoSuchStep {
                        step,
                        first: self.steps.iter().map(|s| s.step).min().unwrap_or(0),
                        last: self.steps.iter().map(|s| s.step).max().unwrap_or(0),
                    })?;
                if self.steps[i].explanation.is_none() {
                    return Err(PlotError::NotExplained(step));
                }
                Ok(i)
            }
        }
    }

    /// The state shown when none is asked for: the paper's 270 m when the route gets there
    /// (the first explained step at or past it), else the middle explained step.
    pub fn default_state(&self) -> Result<usize, PlotError> {
        match self.select(StateSelector::At(PAPER_STATE_M)) {
            Ok(i) => Ok(i),
            Err(PlotError::OutsideRoute { .. } | PlotError::NoExplainedStepPast { .. }) => {
                let explained: Vec<usize> = (0..self.steps.len())
                    .filter(|&i| self.steps[i].explanation.is_some())
                    .collect();
                explained
                    .get(explained.len() / 2)
                    .copied()
                    .ok_or(PlotError::NoExplanations)
            }
            Err(e) => Err(e),
        }
    }

    /// Whether feature `i` has the same value in every explained step.
    pub(crate) fn is_constant(&self, i: usize) -> bool {
        let mut vals = self
            .steps
            .iter()
            .filter_map(|s| s.explanation.as_ref())
            .map(|e| e.feature_values[i]);
        match vals.next() {
            Some(first) => vals.all(|v| v == first),
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StepExplanation;

    fn route(n: u32) -> Route {
        Route {
            feature_names: vec!["velocity".into(), "mystery".into()],
            method: "exact".into(),
            model_id: "m".into(),
            steps: (0..n)
                .map(|i| RouteStep {
                    step: i,
                    time: f64::from(i) * 0.1,
                    position: f64::from(i) * 2.0,
                    velocity: 20.0,
                    speed_limit: 22.0,
                    action: 0.0,
                    explanation: (i % 3 != 1).then(|| StepExplanation {
                        base_value: 0.1,
                        model_output: 0.2,
                        shap: vec![0.1, 0.0],
                        feature_values: vec![20.0 + f64::from(i) * 0.1, 1.0],
                    }),
                })
                .collect(),
        }
    }

    #[test]
    fn names_from_table_1_with_units() {
        let f = route(1).features();
        assert_eq!(f[0].with_unit(), "Velocity [m/s]");
        assert_eq!(f[1].with_unit(), "mystery");
        assert_eq!(
            FeatureInfo::of("prev_acceleration").with_unit(),
            "Previous acceleration [m/s²]"
        );
        assert_eq!(
            FeatureInfo::of("energy_factor").with_unit(),
            "Energy factor"
        );
    }

    #[test]
    fn at_picks_the_first_explained_step_at_or_past() {
        let r = route(100); // positions 0, 2, ..., 198; steps 1, 4, 7, ... unexplained
        assert_eq!(r.select(StateSelector::At(0.0)), Ok(0));
        assert_eq!(r.select(StateSelector::At(3.0)), Ok(2)); // 4 m is step 2
        assert_eq!(r.select(StateSelector::At(2.0)), Ok(2)); // step 1 (2 m) is unexplained
        assert_eq!(r.select(StateSelector::At(7.5)), Ok(5)); // step 4 (8 m) is unexplained
        assert_eq!(r.select(StateSelector::At(198.0)), Ok(99));
        for bad in [-0.5, 198.5, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(
                    r.select(StateSelector::At(bad)),
                    Err(PlotError::OutsideRoute { .. })
                ),
                "{bad}"
            );
        }
        let msg = r.select(StateSelector::At(500.0)).unwrap_err().to_string();
        assert_eq!(msg, "500 m is outside the route (0.0 m to 198.0 m)");
    }

    #[test]
    fn step_must_exist_and_be_explained() {
        let r = route(10);
        assert_eq!(r.select(StateSelector::Step(9)), Ok(9));
        assert_eq!(
            r.select(StateSelector::Step(4)),
            Err(PlotError::NotExplained(4))
        );
        assert_eq!(
            r.select(StateSelector::Step(10)),
            Err(PlotError::NoSuchStep {
                step: 10,
                first: 0,
                last: 9
            })
        );
    }

    #[test]
    fn default_is_270_m_or_the_middle() {
        let r = route(200); // to 398 m: 270 m is step 135 (explained)
        assert_eq!(r.default_state(), Ok(135));
        let short = route(10); // to 18 m: middle of the explained steps 0,2,3,5,6,8,9
        assert_eq!(short.default_state(), Ok(5));
    }

    #[test]
    fn validation_names_the_problem() {
        assert_eq!(route(0).validate(), Err(PlotError::EmptyRoute));
        let mut r = route(5);
        r.steps.iter_mut().for_each(|s| s.explanation = None);
        assert_eq!(r.validate(), Ok(()));
        assert_eq!(r.validate_explained(), Err(PlotError::NoExplanations));
        assert_eq!(
            r.select(StateSelector::Step(0)),
            Err(PlotError::NoExplanations)
        );
        let mut r = route(5);
        if let Some(e) = r.steps[3].explanation.as_mut() {
            e.shap.push(0.0);
        }
        assert_eq!(
            r.validate(),
            Err(PlotError::FeatureCount {
                step: 3,
                what: "shap",
                got: 3,
                expected: 2
            })
        );
        let mut r = route(5);
        if let Some(e) = r.steps[2].explanation.as_mut() {
            e.shap[1] = f64::NAN;
        }
        assert_eq!(
            r.validate().unwrap_err().to_string(),
            "step 2: shap of mystery is not finite (NaN)"
        );
        let mut r = route(5);
        r.steps[4].velocity = f64::INFINITY;
        assert!(matches!(
            r.validate(),
            Err(PlotError::NonFinite { step: 4, .. })
        ));
    }

    #[test]
    fn constant_features() {
        let r = route(6);
        assert!(!r.is_constant(0));
        assert!(r.is_constant(1));
    }
}
