//! The policy without DDS: pairs a state with its preview, checks it against the plausibility
//! envelope, runs the actor, and never returns a non-finite command. An implausible state gets
//! the fallback command; a plausible one outside the training range gets the actor's command
//! and a warning; state jumps (another episode, a far step) are accepted and counted.

use anyhow::{bail, Result};
use rlshap_msgs::{AccelerationCommand, SpeedLimitPreview, VehicleState};
use rlshap_nn::model::ActorModel;
use rlshap_node::{features, Joiner, StepKey};
use rlshap_sim::envelope::{Continuity, Envelope, StepTracker, Verdict};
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
    /// Why the command is the fallback (an error).
    pub problem: Option<String>,
    /// What to note about a normal command, e.g. "outside the training range: velocity = 41.2 m/s".
    pub warning: Option<String>,
}

pub struct PolicyCore {
    model: ActorModel,
    features: Vec<Feature>,
    model_id: String,
    fallback: f64,
    joiner: Joiner<Parts>,
    envelope: Envelope,
    tracker: StepTracker,
    /// The latest jump not yet reported.
    jump: Option<String>,
    pub fallbacks: u64,
    pub commands: u64,
    /// Commands for states outside the plausibility envelope (also counted in `fallbacks`).
    pub implausible: u64,
    /// Commands for plausible states outside the training range.
    pub outside_training: u64,
    /// Actor outputs outside [−1, 1] (an ONNX graph's unbounded output), clipped.
    pub clipped: u64,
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
        let envelope = features::envelope(&features, &model)?;
        let model_id = model.model_id();
        Ok(PolicyCore {
            model,
            features,
            model_id,
            fallback,
            joiner: Joiner::without_dedup(64),
            envelope,
            tracker: StepTracker::default(),
            jump: None,
            fallbacks: 0,
            commands: 0,
            implausible: 0,
            outside_training: 0,
            clipped: 0,
        })
    }

    /// State jumps seen so far (accepted: restarts happen).
    pub fn jumps(&self) -> u64 {
        self.tracker.jumps
    }

    /// Incomplete steps dropped (a state or preview whose partner never came).
    pub fn unjoined(&self) -> u64 {
        self.joiner.evicted()
    }

    /// The latest jump since the last call, described.
    pub fn take_jump(&mut self) -> Option<String> {
        self.jump.take()
    }

    pub fn model_id(&self) -> &str {
        &self.model_id
    }

    /// Offers a message; returns the command once the state and its preview are both in.
    /// Terminal states get no command.
    pub fn offer(&mut self, input: Input) -> Option<Decision> {
        if let Input::State(s) = &input {
            let last = self.tracker.last();
            if self.tracker.observe(s.episode, s.step) == Continuity::Jump {
                let (e, k) = last.unwrap_or_default();
                self.jump = Some(format!(
                    "the state jumped from episode {e} step {k} to episode {} step {} \
                     (accepted; {} jumps so far)",
                    s.episode, s.step, self.tracker.jumps
                ));
            }
        }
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
        let raw = features::raw_values(&self.features, state, preview);
        let verdict = self.envelope.check(&raw, preview.horizon);
        let mut warning = None;
        let (action, problem) = match &verdict {
            Verdict::Implausible(_) => {
                self.implausible += 1;
                (
                    self.fallback,
                    verdict
                        .describe()
                        .map(|why| format!("episode {} step {}: {why}", state.episode, state.step)),
                )
            }
            Verdict::Nominal | Verdict::OutsideTraining(_) => {
                let a = self.model.act(&raw);
                // The graph's own output, before the clip an unbounded ONNX output gets.
                let y = if self.model.clip_appended || self.model.graph().is_some() {
                    self.model.output(&raw)
                } else {
                    a
                };
                if a.is_finite() {
                    if let Some(why) = verdict.describe() {
                        self.outside_training += 1;
                        warning = Some(format!(
                            "episode {} step {}: {why}",
                            state.episode, state.step
                        ));
                    }
                    if y.is_finite() && y.abs() > 1.0 {
                        self.clipped += 1;
                        let note = format!(
                            "episode {} step {}: the actor's output {y} is outside [-1, 1], clipped to {} ({} clipped so far)",
                            state.episode,
                            state.step,
                            a.clamp(-1.0, 1.0),
                            self.clipped
                        );
                        warning = Some(match warning {
                            Some(w) => format!("{w}; {note}"),
                            None => note,
                        });
                    }
                    (a.clamp(-1.0, 1.0), None)
                } else {
                    (
                        self.fallback,
                        Some(format!(
                            "the actor gave {a} at episode {} step {}",
                            state.episode, state.step
                        )),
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
            warning,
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
        // Extreme but finite inputs are implausible: the fallback, naming the feature.
        let (s, p) = msgs(3, 1e300);
        let d = c.decide(&s, &p);
        assert_eq!(d.command.action, 0.0);
        assert!(d.command.fallback);
        assert!(d.problem.unwrap().contains("velocity = 1e300"));
    }

    #[test]
    fn the_issue_s_impossible_state_gets_the_fallback() {
        let mut c = core();
        let (mut s, mut p) = msgs(4, -1e308);
        s.prev_acceleration = 1e308;
        p.current_limit = -5.0;
        p.future_limit_1 = 1e300;
        p.future_distance_1 = -150.0;
        let d = c.decide(&s, &p);
        assert!(d.command.fallback && d.command.action == 0.0);
        let why = d.problem.unwrap();
        assert!(why.contains("implausible input: velocity = -1"), "{why}");
        for (field, x) in [
            ("prev_acceleration", 1e308),
            ("current_limit", -5.0),
            ("future_limit_1", 1e300),
            ("future_distance_1", -150.0),
        ] {
            let (mut s, mut p) = msgs(5, 10.0);
            match field {
                "prev_acceleration" => s.prev_acceleration = x,
                "current_limit" => p.current_limit = x,
                "future_limit_1" => p.future_limit_1 = x,
                _ => p.future_distance_1 = x,
            }
            let d = c.decide(&s, &p);
            assert!(d.command.fallback, "{field}");
            let want = format!("= {}", rlshap_sim::envelope::short(x));
            assert!(d.problem.is_some_and(|w| w.contains(&want)), "{field}");
        }
        assert_eq!((c.implausible, c.fallbacks), (5, 5));
    }

    #[test]
    fn outside_training_is_acted_on_with_a_warning() {
        let mut c = core();
        let (s, p) = msgs(6, 41.2);
        let d = c.decide(&s, &p);
        assert!(!d.command.fallback && d.problem.is_none());
        assert!((-1.0..=1.0).contains(&d.command.action));
        assert_eq!(
            d.warning.as_deref(),
            Some("episode 0 step 6: outside the training range: velocity = 41.2 m/s")
        );
        // Standing still as negative zero or a subnormal: ordinary.
        for v in [-0.0, 5e-324] {
            let (s, p) = msgs(7, v);
            let d = c.decide(&s, &p);
            assert!(!d.command.fallback && d.warning.is_none(), "{v}");
        }
        assert_eq!(c.outside_training, 1);
    }

    #[test]
    fn jumps_are_accepted_and_counted() {
        let mut c = core();
        for step in [0, 1, 1, 2, 9, 3] {
            let (s, p) = msgs(step, 5.0);
            c.offer(Input::Preview(p));
            assert!(c.offer(Input::State(s)).is_some(), "step {step}");
        }
        assert_eq!(c.jumps(), 2);
        assert!(c
            .take_jump()
            .unwrap()
            .contains("from episode 0 step 9 to episode 0 step 3"));
        assert!(c.take_jump().is_none());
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
