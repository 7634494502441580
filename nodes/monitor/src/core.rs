//! The monitor without DDS: joins each explanation with its vehicle state by step, turns the
//! pair into a monitor [`Record`], evaluates the rules, and builds the messages. `monitor_node`
//! feeds it live samples; `rlshap monitor BAG` feeds it a bag's messages in recorded order, so
//! both produce the same events from the same messages.

use rlshap_monitor::{Background, Event, EventKind, Monitor, Record, RuleSet, RuleStatus};
use rlshap_msgs::{
    DiagnosticArray, DiagnosticStatus, Explanation, Header, KeyValue, MonitorEvent, Time,
    VehicleState,
};
use rlshap_node::{Joiner, StepKey};

#[derive(Default)]
struct Parts {
    state: Option<VehicleState>,
    explanation: Option<Explanation>,
}

pub enum Input {
    State(VehicleState),
    Explanation(Explanation),
}

/// The explainer's background set (normalized) and the features it is for.
#[derive(Debug, Clone)]
pub struct BackgroundInfo {
    pub model_id: String,
    pub features: Vec<String>,
    pub set: Background,
}

/// What one offered message produced.
#[derive(Debug, Default)]
pub struct Outcome {
    pub events: Vec<Event>,
    /// A problem to report (a record the monitor could not evaluate, rules that cannot bind).
    pub problem: Option<String>,
    /// A note for the log (e.g. rules disabled for want of a background set).
    pub note: Option<String>,
}

pub struct MonitorCore {
    rules: RuleSet,
    background: Option<BackgroundInfo>,
    monitor: Option<Monitor>,
    joiner: Joiner<Parts>,
    /// Records that could not be evaluated.
    pub invalid: u64,
    /// Events emitted so far.
    pub events: u64,
    /// ERROR events (fired) so far.
    pub errors_fired: u64,
    last_stamp: Time,
}

/// The monitor record of an explanation and the vehicle state it explains.
pub fn record(e: &Explanation, s: &VehicleState) -> Record {
    Record {
        episode: e.episode,
        step: e.step,
        time: e.header.stamp.as_secs_f64(),
        features: e.feature_values.clone(),
        normalized: e.feature_values_normalized.clone(),
        shap: e.shap_values.clone(),
        base_value: e.base_value,
        model_output: e.model_output,
        action: e.policy_action,
        residual: e.additivity_residual,
        status: Some(e.status),
        position: s.position,
        acceleration: s.acceleration,
        jerk: s.jerk,
        power: s.power,
    }
}

/// The stamp of a record time (s), exact for stamps that came from a `Time`.
pub fn stamp(t: f64) -> Time {
    Time::from_nanos((t * 1e9).round().max(0.0) as u64)
}

/// The `MonitorEvent` message of an event.
pub fn event_msg(ev: &Event) -> MonitorEvent {
    MonitorEvent {
        header: Header {
            stamp: stamp(ev.time),
            frame_id: String::new(),
        },
        episode: ev.episode,
        step: ev.step,
        rule_id: ev.rule.clone(),
        kind: match ev.kind {
            EventKind::Fired => MonitorEvent::FIRED,
            EventKind::Cleared => MonitorEvent::CLEARED,
        },
        severity: ev.severity.level(),
        margin: ev.margin,
        message: ev.message.clone(),
        features: ev.features.clone(),
    }
}

/// `/diagnostics`: one status per rule (`monitor_node: <rule id>`; OK while the rule is not
/// active, its severity's level while it is) and the node's own status first.
pub fn diagnostics(
    node: DiagnosticStatus,
    rules: &[RuleStatus],
    last_message: &dyn Fn(&str) -> Option<String>,
    stamp: Time,
) -> DiagnosticArray {
    let mut status = vec![node];
    for r in rules {
        let kv = |k: &str, v: String| KeyValue {
            key: k.to_string(),
            value: v,
        };
        let (level, message) = if let Some(why) = &r.disabled {
            (DiagnosticStatus::OK, format!("disabled: {why}"))
        } else if r.active {
            (
                r.severity.level(),
                last_message(&r.id).unwrap_or_else(|| "active".into()),
            )
        } else {
            (DiagnosticStatus::OK, "ok".into())
        };
        status.push(DiagnosticStatus {
            level,
            name: format!("monitor_node: {}", r.id),
            message,
            hardware_id: "rlshap".into(),
            values: vec![
                kv("severity", r.severity.name().into()),
                kv(
                    "margin",
                    r.margin.map_or("none".into(), |m| format!("{m:.6}")),
                ),
                kv("fired", r.stats.fired.to_string()),
                kv("holding_steps", r.stats.holding.to_string()),
                kv("evaluations", r.stats.evaluations.to_string()),
                kv("features", r.features.join(",")),
                kv("rationale", r.rationale.clone()),
            ],
        });
    }
    DiagnosticArray {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        status,
    }
}

impl MonitorCore {
    pub fn new(rules: RuleSet, background: Option<BackgroundInfo>) -> MonitorCore {
        MonitorCore {
            rules,
            background,
            monitor: None,
            // The explainer may lag the control loop by thousands of steps (its queue holds
            // 4096): states wait for their explanations.
            joiner: Joiner::new(16_384),
            invalid: 0,
            events: 0,
            errors_fired: 0,
            last_stamp: Time::default(),
        }
    }

    /// The rules' state (empty until the first explanation has bound them).
    pub fn status(&self) -> Vec<RuleStatus> {
        self.monitor.as_ref().map_or_else(Vec::new, Monitor::status)
    }

    /// Records evaluated.
    pub fn records(&self) -> u64 {
        self.monitor.as_ref().map_or(0, Monitor::records)
    }

    /// Steps whose state or explanation never arrived.
    pub fn unjoined(&self) -> u64 {
        self.joiner.evicted()
    }

    /// Stamp of the last evaluated record.
    pub fn last_stamp(&self) -> Time {
        self.last_stamp
    }

    /// Offers a message; a step with both its explanation and its state is evaluated.
    pub fn offer(&mut self, input: Input) -> Outcome {
        let key = match &input {
            Input::State(s) => StepKey {
                episode: s.episode,
                step: s.step,
            },
            Input::Explanation(e) => StepKey {
                episode: e.episode,
                step: e.step,
            },
        };
        let Some(p) = self.joiner.offer(
            key,
            |p| match input {
                Input::State(s) => p.state = Some(s),
                Input::Explanation(e) => p.explanation = Some(e),
            },
            |p| p.state.is_some() && p.explanation.is_some(),
        ) else {
            return Outcome::default();
        };
        let (Some(s), Some(e)) = (p.state, p.explanation) else {
            return Outcome::default();
        };
        let mut out = Outcome::default();
        if self.monitor.is_none() {
            let bg = match &self.background {
                Some(b) if b.features == e.feature_names => Some(b.set.clone()),
                Some(b) => {
                    out.note = Some(format!(
                        "the background of {} is for features [{}], the explanations of {} have [{}]: rules that need it are disabled",
                        b.model_id,
                        b.features.join(", "),
                        e.model_id,
                        e.feature_names.join(", ")
                    ));
                    None
                }
                None => None,
            };
            match Monitor::new(&self.rules, &e.feature_names, bg) {
                Ok(m) => {
                    let disabled: Vec<String> = m
                        .status()
                        .into_iter()
                        .filter(|r| r.disabled.is_some())
                        .map(|r| r.id)
                        .collect();
                    if !disabled.is_empty() && out.note.is_none() {
                        out.note = Some(format!(
                            "no background set: rules {} are disabled",
                            disabled.join(", ")
                        ));
                    }
                    self.monitor = Some(m);
                }
                Err(err) => {
                    self.invalid += 1;
                    out.problem = Some(format!("the rules do not fit these explanations: {err}"));
                    return out;
                }
            }
        }
        let Some(m) = self.monitor.as_mut() else {
            return out;
        };
        if m.features() != e.feature_names.as_slice() {
            self.invalid += 1;
            out.problem = Some(format!(
                "step {}: explanation features [{}] differ from the first explanation's",
                e.step,
                e.feature_names.join(", ")
            ));
            return out;
        }
        match m.step(&record(&e, &s)) {
            Ok(ev) => {
                self.last_stamp = e.header.stamp;
                self.events += ev.len() as u64;
                self.errors_fired += ev
                    .iter()
                    .filter(|x| {
                        x.kind == EventKind::Fired && x.severity == rlshap_monitor::Severity::Error
                    })
                    .count() as u64;
                out.events = ev.to_vec();
            }
            Err(err) => {
                self.invalid += 1;
                out.problem = Some(format!("not evaluated: {err}"));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        rlshap_sim::ACTOR_FEATURES
            .iter()
            .map(|f| f.name().to_string())
            .collect()
    }

    fn pair(step: u32, v: f64, shap_v: f64, action: f64) -> (VehicleState, Explanation) {
        let stamp = Time::from_nanos(u64::from(step) * 100_000_000);
        let header = Header {
            stamp,
            frame_id: String::new(),
        };
        let s = VehicleState {
            header: header.clone(),
            step,
            velocity: v,
            ..Default::default()
        };
        let raw = vec![v, 0.5, 13.89, 13.89, 13.89, 150.0, 150.0];
        let e = Explanation {
            header,
            step,
            feature_names: names(),
            feature_values_normalized: raw.iter().map(|x| x / 40.0).collect(),
            feature_values: raw,
            shap_values: vec![shap_v, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0],
            base_value: 0.1,
            model_output: action,
            policy_action: action,
            additivity_residual: 0.0,
            ..Default::default()
        };
        (s, e)
    }

    /// The shipped rules on a hand-made speeding episode: the speeding rule fires after five
    /// steps over the limit with velocity pushing up, in either arrival order, and clears.
    #[test]
    fn speeding_fires_then_clears() {
        let rules = RuleSet::builtin(&names()).unwrap();
        let mut core = MonitorCore::new(rules, None);
        let mut ev = Vec::new();
        for step in 0..30 {
            let (v, sv) = if (5..15).contains(&step) {
                (16.0, 0.2)
            } else {
                (12.0, -0.2)
            };
            let (s, e) = pair(step, v, sv, 0.3);
            let (a, b) = if step % 2 == 0 {
                (Input::State(s), Input::Explanation(e))
            } else {
                (Input::Explanation(e), Input::State(s))
            };
            let o1 = core.offer(a);
            assert!(o1.events.is_empty() && o1.problem.is_none());
            let o = core.offer(b);
            assert!(o.problem.is_none(), "{:?}", o.problem);
            ev.extend(o.events);
        }
        let speeding: Vec<&Event> = ev
            .iter()
            .filter(|e| e.rule == "speeding_velocity_pushes_up")
            .collect();
        assert_eq!(speeding.len(), 2, "{ev:#?}");
        assert_eq!((speeding[0].kind, speeding[0].step), (EventKind::Fired, 9));
        assert_eq!(
            (speeding[1].kind, speeding[1].step),
            (EventKind::Cleared, 19)
        );
        let m = event_msg(speeding[0]);
        assert_eq!((m.kind, m.severity, m.step), (MonitorEvent::FIRED, 2, 9));
        assert_eq!(m.header.stamp, Time::from_nanos(900_000_000));
        assert!(
            m.message.contains("16.0 m/s over the 13.9 m/s limit"),
            "{}",
            m.message
        );
        assert_eq!(core.errors_fired, 1);
        assert_eq!(core.records(), 30);
        // Diagnostics: one status per rule after the node's own; outside_background disabled.
        let st = core.status();
        let d = diagnostics(DiagnosticStatus::default(), &st, &|_| None, Time::default());
        assert_eq!(d.status.len(), 1 + st.len());
        assert!(d.status.iter().all(|s| s.level == DiagnosticStatus::OK));
        assert!(d
            .status
            .iter()
            .any(|s| s.name == "monitor_node: outside_background"
                && s.message.starts_with("disabled")));
    }

    #[test]
    fn a_bad_explanation_is_reported_not_evaluated() {
        let mut core = MonitorCore::new(RuleSet::builtin(&names()).unwrap(), None);
        let (s, mut e) = pair(0, 12.0, f64::NAN, 0.1);
        core.offer(Input::State(s));
        let o = core.offer(Input::Explanation(e.clone()));
        assert!(o.problem.unwrap().contains("is NaN"));
        assert_eq!(core.invalid, 1);
        // Different features later on: reported.
        let (s1, _) = pair(1, 12.0, 0.0, 0.1);
        e.step = 1;
        e.shap_values[0] = 0.0;
        e.feature_names[0] = "other".into();
        core.offer(Input::State(s1));
        let o = core.offer(Input::Explanation(e));
        assert!(o.problem.is_some());
    }
}
