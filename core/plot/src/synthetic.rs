//! A made-up but plausible route for tests, benches and examples: the paper's eight features
//! over 1000 m with three speed-limit changes, SHAP values of both signs and an exactly
//! additive explanation at every step (except every 97th step, left unexplained).

use crate::{Route, RouteStep, StepExplanation};

/// The eight feature names of the paper actor, in input order.
pub const FEATURES: [&str; 8] = [
    "velocity",
    "prev_acceleration",
    "current_speed_limit",
    "future_speed_limit_1",
    "future_speed_limit_2",
    "future_distance_1",
    "future_distance_2",
    "energy_factor",
];

/// A route of `n` steps (0.1 s each) over 1000 m.
pub fn route(n: u32) -> Route {
    let n = n.max(2);
    let signs = [(0.0, 13.9), (250.0, 33.3), (600.0, 11.1), (800.0, 13.9)];
    let limit_at = |x: f64| {
        signs
            .iter()
            .rev()
            .find(|(p, _)| x >= *p)
            .map_or(signs[0].1, |s| s.1)
    };
    let preview = |x: f64| {
        let ahead: Vec<_> = signs
            .iter()
            .filter(|(p, _)| *p > x && *p - x <= 150.0)
            .collect();
        let here = limit_at(x);
        match ahead[..] {
            [] => (here, here, 150.0, 150.0),
            [a] => (a.1, a.1, a.0 - x, 150.0),
            [a, b, ..] => (a.1, b.1, a.0 - x, b.0 - x),
        }
    };
    let base = 0.08;
    let mut prev_a = 0.0;
    let steps = (0..n)
        .map(|i| {
            let t = f64::from(i) / f64::from(n - 1);
            let x = 1000.0 * t;
            let limit = limit_at(x);
            let (l1, l2, d1, d2) = preview(x);
            // Speed lags the limit; the action follows the gap.
            let v = limit * (0.75 + 0.2 * (6.0 * t).sin().abs()) * (0.3 + 0.7 * t.min(0.1) * 10.0);
            let gap = (limit - v) / limit;
            let approach = if d1 < 150.0 && l1 < limit {
                -(150.0 - d1) / 150.0
            } else {
                0.0
            };
            let shap = vec![
                -1.6 * (v / 33.3 - 0.5),     // high speed brakes, low speed accelerates
                0.6 * prev_a,                // inertia
                2.0 * (gap - 0.1),           // room to the limit accelerates
                0.25 * (l1 - limit) / 33.3,  // next limit
                0.05 * (l2 - l1) / 33.3,     // next but one: nearly grey
                0.6 * approach,              // braking before a lower limit
                0.02 * ((d2 - 75.0) / 75.0), // nearly grey
                0.0,                         // constant feature
            ];
            let out = base + shap.iter().sum::<f64>();
            let action = out.clamp(-1.0, 1.0);
            let values = vec![v, prev_a * 3.0, limit, l1, l2, d1, d2, 1.0];
            prev_a = action;
            RouteStep {
                step: i,
                time: f64::from(i) * 0.1,
                position: x,
                velocity: v,
                speed_limit: limit,
                action,
                explanation: (i % 97 != 50).then_some(StepExplanation {
                    base_value: base,
                    model_output: out,
                    shap,
                    feature_values: values,
                }),
            }
        })
        .collect();
    Route {
        feature_names: FEATURES.iter().map(|s| s.to_string()).collect(),
        method: "exact".into(),
        model_id: "synthetic".into(),
        steps,
    }
}
