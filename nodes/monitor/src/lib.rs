//! `monitor_node`: evaluates expert rules (`configs/monitor_rules.yaml` or `--rules FILE`) over
//! every explanation joined with its vehicle state, publishes a `MonitorEvent` on
//! `/longicontrol/monitor_event` whenever a rule fires or clears, and reports one
//! `/diagnostics` status per rule (level from the rule's severity while it is active).

pub mod core;

use crate::core::{diagnostics, event_msg, BackgroundInfo, Input, MonitorCore};
use anyhow::{anyhow, Context, Result};
use clap::Parser;
use rlshap_monitor::{Background, EventKind, RuleSet, Severity};
use rlshap_msgs::{
    DiagnosticArray, DiagnosticStatus, Explanation, MonitorEvent, SpeedLimitPreview, VehicleState,
};
use rlshap_node::diag::Diag;
use rlshap_node::qos::diagnostics_profile;
use rlshap_node::shutdown::Shutdown;
use rlshap_node::{NodeArgs, RosNode, WaitSet};
use ros2_client::ros2::LogLevel;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

/// Expert rules over the live SHAP explanations.
#[derive(Debug, Parser)]
#[command(name = "monitor_node", version, about)]
pub struct Args {
    /// Rules file (YAML); default (or ""): the shipped rules, configs/monitor_rules.yaml.
    #[arg(long)]
    pub rules: Option<String>,
    /// The explained actor (for its background set: the coverage rules); default (or ""): the
    /// shipped actor.
    #[arg(long)]
    pub model: Option<String>,
    /// Background states CSV the explainer uses; default (or ""): the model's own.
    #[arg(long)]
    pub background: Option<String>,
    /// On shutdown, keep evaluating until no explanation arrived for this long (ms): the
    /// explainer drains its queue after the simulator stops.
    #[arg(long, default_value_t = 500)]
    pub quiet_ms: u64,
    /// On shutdown, stop after this long (seconds) at most.
    #[arg(long, default_value_t = 60.0)]
    pub drain_timeout_s: f64,
    /// How a rule's event is logged. `info` (default): at INFO, with the rule's severity in the
    /// text, since an event is a finding about the explanations, published with its severity
    /// on `/longicontrol/monitor_event` and `/diagnostics`; WARN and ERROR lines stay for this
    /// node's own problems (undecodable or invalid input, failed publishing). `severity`: at
    /// the rule's severity, for a deployment whose log is its alarm channel.
    #[arg(long, value_enum, default_value_t = EventLogLevel::Info)]
    pub event_log_level: EventLogLevel,
    #[command(flatten)]
    pub node: NodeArgs,
}

/// How monitor events are logged (see [`Args::event_log_level`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EventLogLevel {
    /// Every event at INFO.
    Info,
    /// A fired event at its rule's severity, a cleared one at INFO.
    Severity,
}

/// The log level and text of a rule's event.
fn event_log(ev: &rlshap_monitor::Event, how: EventLogLevel) -> (LogLevel, String) {
    let verb = match ev.kind {
        EventKind::Fired => "fired",
        EventKind::Cleared => "cleared",
    };
    let level = match (how, ev.kind, ev.severity) {
        (EventLogLevel::Info, _, _) | (_, EventKind::Cleared, _) => LogLevel::Info,
        (EventLogLevel::Severity, _, Severity::Warn) => LogLevel::Warn,
        (EventLogLevel::Severity, _, Severity::Error) => LogLevel::Error,
    };
    let text = format!(
        "rule {} ({}) {verb} at step {} (margin {:.4}): {}",
        ev.rule,
        ev.severity.name().to_lowercase(),
        ev.step,
        ev.margin,
        ev.message
    );
    (level, text)
}

/// The feature names rules may use: every feature the simulator provides.
pub fn known_features() -> Vec<String> {
    rlshap_sim::ALL_FEATURES
        .iter()
        .map(|f| f.name().to_string())
        .collect()
}

/// The rules of `--rules` (empty or absent: the shipped ones). A bad file is a
/// [`rlshap_monitor::RuleError`] (file:line:col: rule: problem).
pub fn load_rules(path: Option<&str>) -> Result<RuleSet> {
    let known = known_features();
    match path.filter(|p| !p.is_empty()) {
        Some(p) => Ok(RuleSet::load(Path::new(p), &known)?),
        None => Ok(RuleSet::builtin(&known)?),
    }
}

/// The explainer's background (normalized like the actor's input) for the coverage rules, or
/// `None` when the model stores none and no CSV is given.
pub fn background_info(model: Option<&str>, csv: Option<&str>) -> Result<Option<BackgroundInfo>> {
    let model = rlshap_node::model::load_arg(model)?;
    let csv = csv.filter(|p| !p.is_empty()).map(Path::new);
    if csv.is_none() && model.background.as_ref().is_none_or(|b| b.is_empty()) {
        return Ok(None);
    }
    let bg = rlshap_node::explain::background(&model, csv)?;
    let set = Background::new(bg.n_features(), bg.rows().to_vec()).map_err(|e| anyhow!(e))?;
    Ok(Some(BackgroundInfo {
        model_id: model.model_id(),
        features: model.feature_names.clone(),
        set,
    }))
}

pub fn run(args: Args, shutdown: Shutdown) -> Result<()> {
    let topics = args.node.topics()?;
    let rules = load_rules(args.rules.as_deref())?;
    let bg = background_info(args.model.as_deref(), args.background.as_deref())
        .context("background set for the coverage rules")?;
    let n_rules = rules.rules.len();
    let mut core = MonitorCore::new(rules, bg);

    let mut ros = RosNode::new("monitor_node", args.node.loopback)?;
    let qos = args.node.qos.profile();
    let mut explanations = ros.subscription::<Explanation>(&topics.explanation, &qos)?;
    let mut states = ros.subscription::<VehicleState>(&topics.state, &qos)?;
    // The previews are not needed (the explanation carries the preview features), but
    // sim_node's `--wait-subscribers` counts subscribers of states and previews alike: a
    // preview reader makes the monitor one of them, so it misses no first state.
    let mut previews = ros.subscription::<SpeedLimitPreview>(&topics.preview, &qos)?;
    let events = ros.publisher::<MonitorEvent>(&topics.monitor_event, &qos)?;
    let diag = ros.publisher::<DiagnosticArray>(&topics.diagnostics, &diagnostics_profile())?;
    let mut ws = WaitSet::new()?;
    ws.add(&mut explanations, 0)?;
    ws.add(&mut states, 1)?;
    ros.log(
        LogLevel::Info,
        &format!(
            "monitoring {} with {n_rules} rules ({})",
            topics.explanation,
            args.rules
                .as_deref()
                .filter(|p| !p.is_empty())
                .unwrap_or(rlshap_monitor::DEFAULT_RULES_FILE)
        ),
    );

    let mut last_diag = Instant::now();
    let mut last_message: BTreeMap<String, String> = BTreeMap::new();
    let mut problem: Option<String> = None;
    let mut note: Option<String> = None;
    let mut last_input = Instant::now();
    let mut stop_at: Option<Instant> = None;
    loop {
        if shutdown.requested() {
            let t = *stop_at.get_or_insert_with(|| {
                Instant::now() + Duration::from_secs_f64(args.drain_timeout_s.max(0.0))
            });
            if last_input.elapsed() >= Duration::from_millis(args.quiet_ms) || Instant::now() > t {
                break;
            }
        }
        ws.wait(Duration::from_millis(50));
        previews.drain();
        // States first: a step's state is published before its explanation.
        let mut inputs: Vec<Input> = states
            .drain()
            .into_iter()
            .map(|(s, _)| Input::State(s))
            .collect();
        inputs.extend(
            explanations
                .drain()
                .into_iter()
                .map(|(e, _)| Input::Explanation(e)),
        );
        let mut changed = false;
        if !inputs.is_empty() {
            last_input = Instant::now();
        }
        for input in inputs {
            let out = core.offer(input);
            if let Some(n) = out.note {
                ros.log(LogLevel::Warn, &n);
                note = Some(n);
            }
            if let Some(p) = out.problem {
                ros.log(LogLevel::Error, &p);
                problem = Some(p);
            }
            for ev in out.events {
                changed = true;
                let (level, text) = event_log(&ev, args.event_log_level);
                ros.log(level, &text);
                if ev.kind == EventKind::Fired {
                    last_message.insert(ev.rule.clone(), ev.message.clone());
                }
                if let Err(e) = events.publish(event_msg(&ev)) {
                    tracing::warn!("monitor event publish failed: {e:?}");
                }
            }
        }
        let due = last_diag.elapsed() >= Duration::from_secs(1)
            || (changed && last_diag.elapsed() >= Duration::from_millis(100));
        if due {
            let undecodable = states.errors + explanations.errors;
            let st = core.status();
            let active = st.iter().filter(|r| r.active).count();
            let mut d = Diag::new("monitor_node")
                .value("rules", st.len())
                .value("active", active)
                .value("records", core.records())
                .value("events", core.events)
                .value("invalid_records", core.invalid)
                .value("unjoined_steps", core.unjoined())
                .value("undecodable_samples", undecodable);
            if let Some(n) = &note {
                d = d.level(DiagnosticStatus::WARN, n.clone());
            }
            if undecodable > 0 {
                d = d.level(DiagnosticStatus::WARN, "undecodable samples received");
            }
            if let Some(p) = problem.take() {
                d = d.level(DiagnosticStatus::ERROR, p);
            }
            let node = d.build(core.last_stamp()).status.remove(0);
            let msg = diagnostics(
                node,
                &st,
                &|id| last_message.get(id).cloned(),
                core.last_stamp(),
            );
            if let Err(e) = diag.publish(msg) {
                tracing::warn!("diagnostics publish failed: {e:?}");
            }
            last_diag = Instant::now();
        }
    }
    ros.log(
        LogLevel::Info,
        &format!(
            "stopping: {} records, {} events ({} of error severity fired), {} invalid",
            core.records(),
            core.events,
            core.errors_fired,
            core.invalid
        ),
    );
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(kind: EventKind, severity: Severity) -> rlshap_monitor::Event {
        rlshap_monitor::Event {
            rule: "outside_background".into(),
            severity,
            kind,
            episode: 0,
            step: 101,
            time: 10.1,
            margin: 0.1,
            message: "state outside".into(),
            features: vec![],
        }
    }

    #[test]
    fn events_log_at_info_by_default_and_at_their_severity_on_request() {
        let fired = event(EventKind::Fired, Severity::Warn);
        let (level, text) = event_log(&fired, EventLogLevel::Info);
        assert_eq!(level, LogLevel::Info);
        assert_eq!(
            text,
            "rule outside_background (warn) fired at step 101 (margin 0.1000): state outside"
        );
        assert!(!text.contains("WARN"));
        assert_eq!(event_log(&fired, EventLogLevel::Severity).0, LogLevel::Warn);
        let err = event(EventKind::Fired, Severity::Error);
        assert_eq!(event_log(&err, EventLogLevel::Severity).0, LogLevel::Error);
        let cleared = event(EventKind::Cleared, Severity::Error);
        assert_eq!(
            event_log(&cleared, EventLogLevel::Severity).0,
            LogLevel::Info
        );
    }
}
