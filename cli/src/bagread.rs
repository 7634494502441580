//! Reads a recorded bag into the plain route data the figures and summaries use.

use crate::error::input;
use anyhow::Result;
use rlshap_bag::Bag;
use rlshap_msgs::{cdr, AccelerationCommand, Explanation, RosMsg, SpeedLimitPreview, VehicleState};
use rlshap_plot::{Route, RouteStep, StepExplanation};
use std::collections::BTreeMap;
use std::path::Path;

/// The first episode of a bag: every state that got a command, with its preview's speed limit,
/// the command's action and the explanation when there is one. Errors (not a bag, truncated,
/// no vehicle states) name the bag.
pub fn route_from_bag(path: &Path) -> Result<Route> {
    let bag = Bag::open(path).map_err(input)?;
    let msgs = bag.messages().map_err(|e| {
        input(format!(
            "{e} (a recording whose recorder was killed can be repaired with `rlshap bag recover`)"
        ))
    })?;
    let mut states: BTreeMap<(u32, u32), VehicleState> = BTreeMap::new();
    let mut limits: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    let mut actions: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    // Per method (a bag may hold explanations of two explainers side by side).
    let mut by_method = ByMethod::new();
    let bad = |topic: &str, e: rlshap_msgs::MsgError| {
        input(format!(
            "{}: a message on {topic} does not decode: {e}",
            path.display()
        ))
    };
    for m in &msgs {
        match m.type_name.as_str() {
            t if t == VehicleState::TYPE_NAME => {
                let s: VehicleState = cdr::decode(&m.data).map_err(|e| bad(&m.topic, e))?;
                states.insert((s.episode, s.step), s);
            }
            t if t == SpeedLimitPreview::TYPE_NAME => {
                let p: SpeedLimitPreview = cdr::decode(&m.data).map_err(|e| bad(&m.topic, e))?;
                limits.insert((p.episode, p.step), p.current_limit);
            }
            t if t == AccelerationCommand::TYPE_NAME => {
                let c: AccelerationCommand = cdr::decode(&m.data).map_err(|e| bad(&m.topic, e))?;
                actions.insert((c.episode, c.step), c.action);
            }
            t if t == Explanation::TYPE_NAME => {
                let e = Explanation::decode_cdr(&m.data).map_err(|e| bad(&m.topic, e))?;
                by_method
                    .entry(e.method.clone())
                    .or_default()
                    .insert((e.episode, e.step), e);
            }
            _ => {}
        }
    }
    // The figures show one method: exact when the bag has it, else the first by name.
    let expl = by_method
        .remove("exact")
        .or_else(|| by_method.values().next().cloned())
        .unwrap_or_default();
    let Some(&(episode, _)) = states.keys().next() else {
        return Err(input(format!(
            "{}: the bag holds no vehicle states",
            path.display()
        )));
    };
    let t0 = states
        .values()
        .find(|s| s.episode == episode)
        .map_or(0.0, |s| s.header.stamp.as_secs_f64());
    let (mut feature_names, mut method, mut model_id) = (Vec::new(), String::new(), String::new());
    let mut steps = Vec::new();
    for ((ep, step), s) in states.range((episode, 0)..=(episode, u32::MAX)) {
        let Some(&action) = actions.get(&(*ep, *step)) else {
            continue;
        };
        let explanation = expl.get(&(*ep, *step)).map(|e| {
            if feature_names.is_empty() {
                feature_names = e.feature_names.clone();
                method = e.method.clone();
                model_id = e.model_id.clone();
            }
            StepExplanation {
                base_value: e.base_value,
                model_output: e.model_output,
                shap: e.shap_values.clone(),
                feature_values: e.feature_values.clone(),
            }
        });
        steps.push(RouteStep {
            step: *step,
            time: s.header.stamp.as_secs_f64() - t0,
            position: s.position,
            velocity: s.velocity,
            speed_limit: limits.get(&(*ep, *step)).copied().unwrap_or(f64::NAN),
            action,
            explanation,
        });
    }
    if steps.is_empty() {
        return Err(input(format!(
            "{}: no vehicle state of episode {episode} has a command",
            path.display()
        )));
    }
    Ok(Route {
        feature_names,
        method,
        model_id,
        steps,
    })
}

/// Explanations per method, each keyed by (episode, step).
pub type ByMethod = BTreeMap<String, BTreeMap<(u32, u32), Explanation>>;

/// Every explanation of a bag grouped by method, keyed by (episode, step) (later duplicates of
/// a step replace earlier ones). Errors name the bag.
pub fn explanations_by_method(path: &Path) -> Result<ByMethod> {
    let bag = Bag::open(path).map_err(input)?;
    let msgs = bag.messages().map_err(input)?;
    let mut out = ByMethod::new();
    for m in msgs
        .iter()
        .filter(|m| m.type_name == Explanation::TYPE_NAME)
    {
        let e = Explanation::decode_cdr(&m.data).map_err(|e| {
            input(format!(
                "{}: a message on {} does not decode: {e}",
                path.display(),
                m.topic
            ))
        })?;
        out.entry(e.method.clone())
            .or_default()
            .insert((e.episode, e.step), e);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlshap_plot::raster::Raster;
    use rlshap_plot::{
        render_breakdown, render_course, render_rl_shap, Format, PanelKind, RenderOptions, Rgb,
        BASE_LINE,
    };

    fn committed_bag() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../bags/paper_route")
    }

    /// The committed paper-route bag renders all three figures meaningfully.
    #[test]
    fn committed_bag_renders_all_three_figures() {
        let route = route_from_bag(&committed_bag()).unwrap();
        assert!(route.steps.len() > 300 && route.steps.iter().all(|s| s.explanation.is_some()));
        assert_eq!(route.method, "exact");
        let opts = RenderOptions::default();
        let course = render_course(&route, &opts, Format::Png).unwrap();
        let diagram = render_rl_shap(&route, &opts, Format::Png).unwrap();
        let at = route.select(rlshap_plot::StateSelector::At(270.0)).unwrap();
        let breakdown = render_breakdown(&route, at, Format::Png).unwrap();
        for f in [&course, &breakdown, &diagram] {
            assert!(
                f.width >= 800 && f.height >= 400,
                "{}x{}",
                f.width,
                f.height
            );
        }
        let img = Raster::decode_png(&diagram.bytes).unwrap();
        // Features whose SHAP values are strongly of both signs show red and blue pixels.
        let mut checked = 0;
        // (velocity and the current limit: the route's long stretches of strong SHAP values)
        for i in [0, 2] {
            let shap: Vec<f64> = route
                .steps
                .iter()
                .filter_map(|s| s.explanation.as_ref().map(|e| e.shap[i]))
                .collect();
            let strong = |pred: &dyn Fn(f64) -> bool| {
                shap.iter().filter(|&&v| pred(v)).count() * 20 >= shap.len()
            };
            assert!(
                strong(&|v| v > 0.3) && strong(&|v| v < -0.3),
                "feature {i}: SHAP values of both signs expected"
            );
            checked += 1;
            let area = diagram.panel(PanelKind::Feature(i)).unwrap();
            assert!(img.count(area, Rgb::is_reddish) > 20, "feature {i}: no red");
            assert!(img.count(area, Rgb::is_bluish) > 20, "feature {i}: no blue");
        }
        assert!(
            checked >= 1,
            "no feature with strong SHAP values of both signs"
        );
        let action = diagram.panel(PanelKind::Action).unwrap();
        let (_, n) = img.best_row(action, |p| p == BASE_LINE);
        assert!(
            n > (action.x1 - action.x0) / 2,
            "grey base line in the action panel"
        );
    }

    #[test]
    fn bags_without_explanations_or_states_are_errors() {
        let d = tempfile::tempdir().unwrap();
        assert!(route_from_bag(d.path()).is_err());
        let junk = d.path().join("x.mcap");
        std::fs::write(&junk, b"\x89MCAP0\r\ntruncated").unwrap();
        assert!(route_from_bag(&junk).is_err());
    }
}
