//! The policy without DDS: pairs a state with its preview, runs the actor, and never returns a
//! non-finite command.

use anyhow::{bail, Result};
use rlshap_msgs::{AccelerationCommand, SpeedLimitPreview, VehicleState};
use rlshap_nn::model::ActorModel;
use rlshap_node::{features, Joiner, StepKey};
use rlshap_sim::Feature;

#[derive(Default)]
struct Parts {
    state: Option<VehicleState>,
    preview: Option<SpeedLimitPreview>,
}

/// A command, and what was wrong when it is a fallback.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub command: AccelerationCommand,
    pub problem: Option<String>,
}

pub struct PolicyCore {
    model: ActorModel,
    features: Vec<Feature>,
    model_id: String,
    fallback: f64,
    joiner: Joiner<Parts>,
    pub fallbacks: u64,
    pub commands: u64,
}

pub enum Input {
    State(VehicleState),
    Preview(SpeedLimitPreview),
}

impl PolicyCore {
    /// `fallback` is the action sent when the input is invalid (finite, in [−1, 1]).
    pub fn new(model: ActorModel, fallback: f64) -> Result<PolicyCore> {
        if !(fallback.is_finite() && (-1.0..=1.0).contains(&fallback)) {
            bail!("the fallback action {fallback} must be a finite number in [-1, 1]");
        }
        let features = features::resolve(&model.feature_names)?;
        let model_id = model.model_id();
        Ok(PolicyCore {
            model,
            features,
            model_id,
            fallback,
            joiner: Joiner::without_dedup(64),
            fallbacks: 0,
            commands: 0,
        })
    }

    pub fn model_id(&self) -> &str {
        &self.model_id
    }

    /// Offers a message; returns the command once the state and its preview are both in.
    /// Terminal states get no command.
    pub fn offer(&mut self, input: Input) -> Option<Decision> {
        let (key, parts) = match input {
            Input::State(s) => (
                StepKey {
                    episode: s.episode,
                    step: s.step,
                },
                Parts {
                    state: Some(s),
                    preview: None,
                },
            ),
            Input::Preview(p) => (
                StepKey {
                    episode: p.episode,
                    step: p.step,
                },
                Parts {
                    state: None,
                    preview: Some(p),
                },
            ),
        };
        let joined = self.joiner.offer(
            key,
            |p| {
                if parts.state.is_some() {
                    p.state = parts.state;
                }
                if parts.preview.is_some() {
                    p.preview = parts.preview;
                }
            },
            |p| p.state.is_some() && p.preview.is_some(),
        )?;
        let (state, preview) = (joined.state?, joined.preview?);
        if state.terminated || state.truncated {
            return None;
        }
        Some(self.decide(&state, &preview))
    }

    /// The command for one state.
    pub fn decide(&mut self, state: &VehicleState, preview: &SpeedLimitPreview) -> Decision {
        let (action, problem) = match features::values(&self.features, state, preview) {
            Err(why) => (
                self.fallback,
                Some(format!("invalid input at step {}: {why}", state.step)),
            ),
            Ok(raw) => {
                let a = self.model.act(&raw);
                if a.is_finite() {
                    (a.clamp(-1.0, 1.0), None)
                } else {
                    (
                        self.fallback,
                        Some(format!("the actor gave {a} at step {}", state.step)),
                    )
                }
            }
        };
        if problem.is_some() {
            self.fallbacks += 1;
        }
        self.commands += 1;
        Decision {
            command: AccelerationCommand {
                header: state.header.clone(),
                episode: state.episode,
                step: state.step,
                action,
                model_id: self.model_id.clone(),
                fallback: problem.is_some(),
            },
            problem,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn core() -> PolicyCore {
        let paper = rlshap_node::model::paper_actor_path();
        PolicyCore::new(rlshap_node::model::load(Some(&paper)).unwrap(), 0.0).unwrap()
    }

    fn msgs(step: u32, v: f64) -> (VehicleState, SpeedLimitPreview) {
        let s = VehicleState {
            step,
            velocity: v,
            energy_factor: 1.0,
            ..Default::default()
        };
        let p = SpeedLimitPreview {
            step,
            current_limit: 50.0 / 3.6,
            future_limit_1: 50.0 / 3.6,
            future_limit_2: 50.0 / 3.6,
            future_distance_1: 150.0,
            future_distance_2: 150.0,
            horizon: 150.0,
            ..Default::default()
        };
        (s, p)
    }

    #[test]
    fn pairs_state_and_preview_in_any_order() {
        let mut c = core();
        let (s, p) = msgs(0, 0.0);
        assert!(c.offer(Input::Preview(p.clone())).is_none());
        let d = c.offer(Input::State(s.clone())).unwrap();
        // The paper's actor accelerates fully at the start of the route (its README).
        assert!(
            (d.command.action - 1.0).abs() < 1e-3,
            "{}",
            d.command.action
        );
        assert!(!d.command.fallback && d.problem.is_none());
        // A re-sent pair is answered again (lockstep resend).
        assert!(c.offer(Input::State(s)).is_none());
        assert!(c.offer(Input::Preview(p)).is_some());
    }

    #[test]
    fn invalid_input_gets_the_fallback_never_nan() {
        let mut c = core();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, p) = msgs(1, bad);
            let d = c.decide(&s, &p);
            assert_eq!(d.command.action, 0.0);
            assert!(d.command.fallback);
            assert!(d.problem.unwrap().contains("velocity"));
        }
        let (s, mut p) = msgs(2, 10.0);
        p.future_distance_1 = f64::NAN;
        assert!(c.decide(&s, &p).command.fallback);
        assert_eq!(c.fallbacks, 4);
        // Extreme but finite inputs still give a finite action in [-1, 1].
        let (s, p) = msgs(3, 1e300);
        let a = c.decide(&s, &p).command.action;
        assert!(a.is_finite() && (-1.0..=1.0).contains(&a));
    }

    #[test]
    fn terminal_states_get_no_command_and_bad_fallback_is_rejected() {
        let mut c = core();
        let (mut s, p) = msgs(5, 10.0);
        s.terminated = true;
        c.offer(Input::Preview(p));
        assert!(c.offer(Input::State(s)).is_none());
        assert!(PolicyCore::new(rlshap_node::model::load(None).unwrap(), f64::NAN).is_err());
        assert!(PolicyCore::new(rlshap_node::model::load(None).unwrap(), 2.0).is_err());
    }
}
