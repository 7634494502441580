//! `launch_configs/foxglove_layout.json`: every message path in it resolves against the suite's
//! message definitions (topic → type → fields, array indexing, filters, Foxglove's `{sec, nsec}`
//! time), plotted paths end on numbers, and the split tree and panel configs agree.

#![allow(clippy::unwrap_used)]

use rlshap_msgs::idl::{Array, BaseType, FieldType};
use rlshap_msgs::registry::Registry;
use rlshap_msgs::{
    AccelerationCommand, Clock, DiagnosticArray, Explanation, MonitorEvent, RosMsg,
    SpeedLimitPreview, VehicleState,
};
use rlshap_node::topics::Topics;
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

fn layout() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch_configs/foxglove_layout.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The type published on each of the suite's topics.
fn topic_type(topic: &str) -> Option<&'static str> {
    let t = Topics::default();
    [
        (t.state, VehicleState::TYPE_NAME),
        (t.preview, SpeedLimitPreview::TYPE_NAME),
        (t.command, AccelerationCommand::TYPE_NAME),
        (t.explanation, Explanation::TYPE_NAME),
        (t.monitor_event, MonitorEvent::TYPE_NAME),
        (t.clock, Clock::TYPE_NAME),
        (t.diagnostics, DiagnosticArray::TYPE_NAME),
    ]
    .into_iter()
    .find(|(name, _)| name == topic)
    .map(|(_, ty)| ty)
}

/// Where a path has got to: a message, or a field's value (possibly an array).
#[derive(Debug, Clone)]
enum At {
    Msg(String),
    Value(FieldType),
}

fn enter(ft: FieldType) -> At {
    match (&ft.base, ft.array) {
        (BaseType::Nested(n), Array::None) => At::Msg(n.clone()),
        _ => At::Value(ft),
    }
}

/// Fields of a message as Foxglove shows them: ROS 2 `builtin_interfaces/Time` is `{sec, nsec}`.
fn field(reg: &Registry, msg: &str, name: &str) -> Result<FieldType, String> {
    if msg == "builtin_interfaces/msg/Time" {
        return match name {
            "sec" => Ok(FieldType {
                base: BaseType::Int32,
                array: Array::None,
            }),
            "nsec" => Ok(FieldType {
                base: BaseType::UInt32,
                array: Array::None,
            }),
            _ => Err(format!("Time has sec and nsec in Foxglove, not '{name}'")),
        };
    }
    let def = reg.get(msg).map_err(|e| e.to_string())?;
    def.fields
        .iter()
        .find(|f| f.name == name)
        .map(|f| f.ty.clone())
        .ok_or_else(|| {
            let names: Vec<_> = def.fields.iter().map(|f| f.name.as_str()).collect();
            format!("{msg} has no field '{name}' (fields: {})", names.join(", "))
        })
}

/// Resolves a Foxglove message path (`/topic.field[0].sub{a==1}.@modifier`) to what it
/// points at.
fn resolve(path: &str) -> Result<At, String> {
    let reg = Registry::builtin();
    let (topic, mut rest) = match path.find(['.', '[', '{']) {
        Some(i) => (&path[..i], &path[i..]),
        None => (path, ""),
    };
    let ty = topic_type(topic).ok_or_else(|| format!("'{topic}' is not a topic of the suite"))?;
    let mut at = At::Msg(ty.to_string());
    while !rest.is_empty() {
        if let Some(m) = rest.strip_prefix(".@") {
            // Modifiers (.@derivative, .@abs, ...) end the path and keep the value's type.
            if m.is_empty() || !m.chars().all(|c| c.is_ascii_alphanumeric()) {
                return Err(format!("bad modifier in {path}"));
            }
            break;
        } else if let Some(r) = rest.strip_prefix('.') {
            let end = r.find(['.', '[', '{']).unwrap_or(r.len());
            let name = &r[..end];
            let At::Msg(msg) = &at else {
                return Err(format!("'.{name}' in {path}: not inside a message"));
            };
            at = enter(field(reg, msg, name)?);
            rest = &r[end..];
        } else if let Some(r) = rest.strip_prefix('[') {
            let end = r
                .find(']')
                .ok_or_else(|| format!("unclosed '[' in {path}"))?;
            let idx = &r[..end];
            let ok = idx.parse::<i64>().is_ok()
                || idx.split_once(':').is_some_and(|(a, b)| {
                    (a.is_empty() || a.parse::<i64>().is_ok())
                        && (b.is_empty() || b.parse::<i64>().is_ok())
                });
            if !ok {
                return Err(format!("bad index '[{idx}]' in {path}"));
            }
            match &at {
                At::Value(ft) if ft.array != Array::None => {
                    at = enter(FieldType {
                        base: ft.base.clone(),
                        array: Array::None,
                    })
                }
                other => return Err(format!("'[{idx}]' in {path}: {other:?} is not an array")),
            }
            rest = &r[end + 1..];
        } else if let Some(r) = rest.strip_prefix('{') {
            let end = r
                .find('}')
                .ok_or_else(|| format!("unclosed '{{' in {path}"))?;
            let cond = &r[..end];
            let (name, _) = cond
                .split_once("==")
                .ok_or_else(|| format!("filter '{{{cond}}}' in {path} needs '=='"))?;
            let At::Msg(msg) = &at else {
                return Err(format!("filter in {path}: not on a message"));
            };
            field(reg, msg, name.trim())?;
            rest = &r[end + 1..];
        } else {
            return Err(format!("cannot parse '{rest}' in {path}"));
        }
    }
    Ok(at)
}

fn is_number(at: &At) -> bool {
    matches!(at, At::Value(FieldType { base, array: Array::None })
        if !matches!(base, BaseType::String(_) | BaseType::Nested(_)))
}

/// Every (panel id, path, plotted) in the layout.
fn paths(layout: &Value) -> Vec<(String, String, bool)> {
    let mut out = Vec::new();
    for (id, cfg) in layout["configById"].as_object().unwrap() {
        for p in cfg["paths"].as_array().into_iter().flatten() {
            let plotted = id.starts_with("Plot!");
            out.push((
                id.clone(),
                p["value"].as_str().unwrap().to_string(),
                plotted,
            ));
        }
        for key in ["topicPath", "xAxisPath"] {
            if let Some(v) = cfg.get(key) {
                let v = v.get("value").unwrap_or(v);
                out.push((
                    id.clone(),
                    v.as_str().unwrap().to_string(),
                    key == "xAxisPath",
                ));
            }
        }
    }
    out
}

fn panel_ids(node: &Value, out: &mut BTreeSet<String>) {
    match node {
        Value::String(id) => {
            out.insert(id.clone());
        }
        Value::Object(o) => {
            assert!(
                matches!(o["direction"].as_str(), Some("row" | "column")),
                "{o:?}"
            );
            panel_ids(&o["first"], out);
            panel_ids(&o["second"], out);
        }
        other => panic!("bad layout node {other}"),
    }
}

#[test]
fn every_message_path_resolves_against_the_message_definitions() {
    let layout = layout();
    let all = paths(&layout);
    assert!(all.len() >= 13, "{all:?}");
    for (id, path, plotted) in &all {
        let at = resolve(path).unwrap_or_else(|e| panic!("{id}: {e}"));
        if *plotted {
            assert!(
                is_number(&at),
                "{id}: {path} does not end on a number: {at:?}"
            );
        } else {
            assert!(matches!(at, At::Msg(_)), "{id}: {path} is not a message");
        }
    }
    for (id, cfg) in layout["configById"].as_object().unwrap() {
        for p in cfg["paths"].as_array().into_iter().flatten() {
            assert!(
                matches!(
                    p["timestampMethod"].as_str(),
                    Some("receiveTime" | "headerStamp")
                ),
                "{id}: {p}"
            );
        }
    }
}

#[test]
fn the_panels_the_issue_asks_for() {
    let layout = layout();
    let cfg = &layout["configById"];
    let values = |id: &str| -> Vec<String> {
        cfg[id]["paths"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["value"].as_str().unwrap().to_string())
            .collect()
    };
    let t = Topics::default();
    let speed = values("Plot!speed");
    assert!(speed.contains(&format!("{}.velocity", t.state)));
    assert!(speed.contains(&format!("{}.current_limit", t.preview)));
    let action = values("Plot!action");
    assert!(action.contains(&format!("{}.action", t.command)));
    assert!(action.contains(&format!("{}.base_value", t.explanation)));
    // The seven SHAP values, in the paper actor's input order, labelled with the feature names.
    let shap = cfg["Plot!shap"]["paths"].as_array().unwrap();
    assert_eq!(shap.len(), 7);
    for (i, (p, f)) in shap.iter().zip(rlshap_sim::ACTOR_FEATURES).enumerate() {
        assert_eq!(
            p["value"].as_str().unwrap(),
            format!("{}.shap_values[{i}]", t.explanation)
        );
        assert_eq!(p["label"].as_str().unwrap(), f.name());
    }
    assert_eq!(
        cfg["RawMessages!explanation"]["topicPath"]
            .as_str()
            .unwrap(),
        t.explanation
    );
    // Split tree and panel configs name the same panels.
    let mut ids = BTreeSet::new();
    panel_ids(&layout["layout"], &mut ids);
    let configured: BTreeSet<String> = cfg.as_object().unwrap().keys().cloned().collect();
    assert_eq!(ids, configured);
}

#[test]
fn the_resolver_rejects_what_foxglove_would_not_show() {
    for bad in [
        "/longicontrol/explanations.base_value",   // no such topic
        "/longicontrol/explanation.shap_value[0]", // no such field
        "/longicontrol/explanation.base_value[0]", // not an array
        "/longicontrol/explanation.shap_values.x", // field of an array
        "/longicontrol/explanation.header.stamp.nanosec", // Foxglove says nsec
        "/longicontrol/explanation.shap_values[a]",
        "/diagnostics.status[:]{nam==\"x\"}.level",
    ] {
        assert!(resolve(bad).is_err(), "{bad} resolved");
    }
    for good in [
        "/longicontrol/explanation.header.stamp.nsec",
        "/longicontrol/explanation.shap_values[-1]",
        "/longicontrol/explanation.feature_values[1:3]",
        "/diagnostics.status[:]{name==\"policy_node\"}.level",
        "/clock.clock.sec",
        "/longicontrol/vehicle_state.velocity.@derivative",
    ] {
        resolve(good).unwrap_or_else(|e| panic!("{good}: {e}"));
    }
    assert!(is_number(
        &resolve("/longicontrol/vehicle_state.speeding").unwrap()
    ));
    assert!(!is_number(
        &resolve("/longicontrol/explanation.method").unwrap()
    ));
    assert!(!is_number(
        &resolve("/longicontrol/explanation.shap_values").unwrap()
    ));
}
