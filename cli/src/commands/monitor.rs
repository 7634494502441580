//! `rlshap monitor BAG`: the explanation monitor on a recorded bag — the same evaluator and the
//! same joining as `monitor_node`, fed the bag's messages in recorded order. Prints the events
//! and a per-rule summary; exit 1 when an ERROR rule fired, 2 on bad input.

use crate::error::input;
use anyhow::{anyhow, Result};
use clap::Args;
use rlshap_bag::Bag;
use rlshap_monitor::{Event, EventKind, Profile, RuleStatus, Severity};
use rlshap_monitor_node::core::{event_msg, Input, MonitorCore};
use rlshap_msgs::{cdr, Explanation, MonitorEvent, RosMsg, VehicleState};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// Bag directory (or one .mcap file).
    #[arg(value_name = "BAG")]
    pub bag: PathBuf,
    /// Rules file (YAML); default: the shipped rules (configs/monitor_rules.yaml, embedded).
    #[arg(long, value_name = "FILE")]
    pub rules: Option<PathBuf>,
    /// The explained actor, for its background set (coverage rules); default: the shipped actor.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Background states CSV the explainer used; default: the model's own.
    #[arg(long, value_name = "FILE")]
    pub background: Option<PathBuf>,
    /// Print one JSON object (events, per-rule summary, and the events recorded live in the
    /// bag) instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Also write the bag's mean |SHAP| per feature as a reference profile for drift rules.
    #[arg(long, value_name = "FILE")]
    pub write_profile: Option<PathBuf>,
}

/// The monitor's result on a bag.
#[derive(Debug, Serialize)]
pub struct Replay {
    pub bag: String,
    pub rules_file: String,
    pub records: u64,
    pub invalid_records: u64,
    pub events: Vec<Event>,
    pub rules: Vec<RuleStatus>,
    /// `MonitorEvent` messages a live monitor_node published into the bag, if any.
    pub recorded_events: Vec<MonitorEvent>,
    pub error_events: u64,
    /// The smallest episode with vehicle states (the one `rlshap plot` draws).
    pub first_episode: Option<u32>,
}

fn path_str(p: &Option<PathBuf>) -> Option<String> {
    p.as_ref().map(|p| p.display().to_string())
}

/// Runs the rules over a bag. Errors are input errors (bag, rules file, model).
pub fn replay(a: &MonitorArgs) -> Result<Replay> {
    let rules = rlshap_monitor_node::load_rules(path_str(&a.rules).as_deref()).map_err(input)?;
    let bg = rlshap_monitor_node::background_info(
        path_str(&a.model).as_deref(),
        path_str(&a.background).as_deref(),
    )
    .map_err(|e| input(rlshap_node::logging::error_line(&e)))?;
    let rules_file = rules.file.clone();
    let mut core = MonitorCore::new(rules, bg);
    let bag = Bag::open(&a.bag).map_err(input)?;
    let msgs = bag.messages().map_err(|e| {
        input(format!(
            "{e} (a recording whose recorder was killed can be repaired with `rlshap bag recover`)"
        ))
    })?;
    let bad = |topic: &str, e: rlshap_msgs::MsgError| {
        input(format!(
            "{}: a message on {topic} does not decode: {e}",
            a.bag.display()
        ))
    };
    let mut events = Vec::new();
    let mut recorded = Vec::new();
    let mut explanations = 0usize;
    let mut shap_names: Vec<String> = Vec::new();
    let mut shap_rows: Vec<Vec<f64>> = Vec::new();
    let (mut model_id, mut method) = (String::new(), String::new());
    let mut first_episode: Option<u32> = None;
    for m in &msgs {
        let inp = match m.type_name.as_str() {
            t if t == VehicleState::TYPE_NAME => {
                let s: VehicleState = cdr::decode(&m.data).map_err(|e| bad(&m.topic, e))?;
                first_episode = Some(first_episode.map_or(s.episode, |e| e.min(s.episode)));
                Input::State(s)
            }
            t if t == Explanation::TYPE_NAME => {
                let e = Explanation::decode_cdr(&m.data).map_err(|e| bad(&m.topic, e))?;
                explanations += 1;
                if a.write_profile.is_some() {
                    if shap_names.is_empty() {
                        shap_names = e.feature_names.clone();
                        model_id = e.model_id.clone();
                        method = e.method.clone();
                    }
                    shap_rows.push(e.shap_values.clone());
                }
                Input::Explanation(e)
            }
            t if t == MonitorEvent::TYPE_NAME => {
                recorded.push(cdr::decode(&m.data).map_err(|e| bad(&m.topic, e))?);
                continue;
            }
            _ => continue,
        };
        let out = core.offer(inp);
        if let Some(n) = out.note {
            tracing::warn!("{}: {n}", a.bag.display());
        }
        if let Some(p) = out.problem {
            return Err(input(format!("{}: {p}", a.bag.display())));
        }
        events.extend(out.events);
    }
    if explanations == 0 {
        return Err(input(format!(
            "{}: the bag holds no explanations",
            a.bag.display()
        )));
    }
    if core.records() == 0 {
        return Err(input(format!(
            "{}: no explanation has its vehicle state in the bag",
            a.bag.display()
        )));
    }
    let replay = Replay {
        bag: a.bag.display().to_string(),
        rules_file,
        records: core.records(),
        invalid_records: core.invalid,
        error_events: core.errors_fired,
        first_episode,
        events,
        rules: core.status(),
        recorded_events: recorded,
    };
    if let Some(out) = &a.write_profile {
        let records: Vec<rlshap_monitor::Record> = shap_rows
            .into_iter()
            .map(|shap| rlshap_monitor::Record {
                shap,
                ..Default::default()
            })
            .collect();
        let p = Profile::from_records(
            &records,
            &shap_names,
            &a.bag.display().to_string(),
            &model_id,
            &method,
        );
        let text = serde_json::to_string_pretty(&p)? + "\n";
        rlshap_nn::model::write_atomic(out, text.as_bytes())
            .map_err(|e| anyhow!("{}: {e}", out.display()))?;
    }
    Ok(replay)
}

pub fn run(a: MonitorArgs) -> Result<()> {
    let r = replay(&a)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print_tables(&r);
    }
    if let Some(p) = &a.write_profile {
        eprintln!("profile: {}", p.display());
    }
    finish(&r)
}

/// The spans of `route` (a bag's first episode) during which rules were active.
pub fn alarms(r: &Replay, route: &rlshap_plot::Route) -> Vec<rlshap_plot::Alarm> {
    let index = |step: u32| route.steps.iter().position(|s| s.step >= step);
    let last = route.steps.len().saturating_sub(1);
    let mut open: std::collections::BTreeMap<&str, usize> = Default::default();
    let mut out = Vec::new();
    for e in r
        .events
        .iter()
        .filter(|e| Some(e.episode) == r.first_episode)
    {
        match e.kind {
            EventKind::Fired => {
                if let Some(i) = index(e.step) {
                    open.insert(&e.rule, i);
                }
            }
            EventKind::Cleared => {
                if let Some(from) = open.remove(e.rule.as_str()) {
                    out.push(rlshap_plot::Alarm {
                        from,
                        to: index(e.step).unwrap_or(last).max(from),
                        error: e.severity == Severity::Error,
                        rule: e.rule.clone(),
                    });
                }
            }
        }
    }
    for (rule, from) in open {
        let error = r
            .rules
            .iter()
            .any(|s| s.id == rule && s.severity == Severity::Error);
        out.push(rlshap_plot::Alarm {
            from,
            to: last.max(from),
            error,
            rule: rule.to_string(),
        });
    }
    out.sort_by_key(|a| a.from);
    out
}

/// Exit status: an error naming the ERROR rules that fired (exit 1), else success.
pub fn finish(r: &Replay) -> Result<()> {
    let fired: Vec<&str> = r
        .rules
        .iter()
        .filter(|s| s.severity == Severity::Error && s.stats.fired > 0)
        .map(|s| s.id.as_str())
        .collect();
    if fired.is_empty() {
        Ok(())
    } else {
        Err(anyhow!(
            "{}: ERROR rules fired: {}",
            r.bag,
            fired.join(", ")
        ))
    }
}

fn print_tables(r: &Replay) {
    println!(
        "{}: {} explained steps, rules {}",
        r.bag, r.records, r.rules_file
    );
    if r.events.is_empty() {
        println!("no rule fired");
    } else {
        println!(
            "{:>3} {:>6} {:>8} {:<34} {:<5} {:<7} {:>9}  message",
            "ep", "step", "t [s]", "rule", "sev", "event", "margin"
        );
        for e in &r.events {
            println!(
                "{:>3} {:>6} {:>8.1} {:<34} {:<5} {:<7} {:>9.4}  {}",
                e.episode,
                e.step,
                e.time,
                e.rule,
                e.severity.name(),
                match e.kind {
                    EventKind::Fired => "fired",
                    EventKind::Cleared => "cleared",
                },
                e.margin,
                e.message
            );
        }
    }
    println!();
    println!(
        "{:<34} {:<5} {:>6} {:>8} {:>8} {:>10} {:>7}",
        "rule", "sev", "fired", "holding", "active", "max margin", "now"
    );
    for s in &r.rules {
        let now = if s.disabled.is_some() {
            "off"
        } else if s.active {
            "ACTIVE"
        } else {
            "ok"
        };
        println!(
            "{:<34} {:<5} {:>6} {:>8} {:>8} {:>10} {:>7}",
            s.id,
            s.severity.name(),
            s.stats.fired,
            s.stats.holding,
            s.stats.active_steps,
            s.stats
                .max_margin
                .map_or("-".to_string(), |m| format!("{m:.4}")),
            now
        );
    }
    if !r.recorded_events.is_empty() {
        let same = same_events(&r.events, &r.recorded_events);
        println!(
            "\n{} events recorded live by monitor_node: {}",
            r.recorded_events.len(),
            if same {
                "the same as replayed"
            } else {
                "DIFFERENT from the replay"
            }
        );
    }
}

/// Replayed events equal the recorded ones, field for field.
pub fn same_events(replayed: &[Event], recorded: &[MonitorEvent]) -> bool {
    replayed.len() == recorded.len()
        && replayed
            .iter()
            .zip(recorded)
            .all(|(a, b)| &event_msg(a) == b)
}
