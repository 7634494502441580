//! `rlshap reproduce-paper`: the paper's own actor on the paper's route, Figure 4 and Figure 5.
#![allow(clippy::unwrap_used)]

use rlshap_nn::ActorModel;
use rlshap_plot::raster::Raster;
use rlshap_plot::PixelRect;
use serde_json::Value;
use std::path::Path;

mod common;
use common::{repo, rlshap, stderr};

fn f(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for p in path {
        x = &x[*p];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number: {x}"))
}

/// Reddish and bluish pixels below the speed panel (whose speed line is blue itself).
fn shap_colours(png: &Path) -> (usize, usize) {
    let r = Raster::decode_png(&std::fs::read(png).unwrap()).unwrap();
    let below = PixelRect {
        x0: 0,
        y0: r.height / 8,
        x1: r.width,
        y1: r.height,
    };
    (
        r.count(below, |c| c.is_reddish()),
        r.count(below, |c| c.is_bluish()),
    )
}

/// The whole reproduction, as a user runs it: drive, deep and exact over all ~850 states
/// against the ~850-row logged background, table, figures.
#[test]
fn reproduces_figure_4_and_draws_figure_5_with_both_methods() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let o = rlshap(&["reproduce-paper", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(
        table.contains("reproduced: deep is within 0.005"),
        "{table}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("figure4.txt")).unwrap(),
        table
    );

    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("figure4.json")).unwrap()).unwrap();
    assert_eq!(r["is_paper_actor"], true);
    assert_eq!(r["reproduced"], true);
    assert_eq!(r["index"], 270);

    // The route: finished, about 850 logged states, the limit changes where the original's
    // figure shows them (about 234, 361 and 623).
    assert_eq!(r["route"]["finished"], true);
    let steps = r["route"]["steps"].as_u64().unwrap();
    assert!((800..900).contains(&steps), "{steps} steps");
    let changes: Vec<u64> = r["route"]["limit_changes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(changes.len(), 3, "{changes:?}");
    for (got, want) in changes.iter().zip([234u64, 361, 623]) {
        assert!(
            got.abs_diff(want) <= 3,
            "limit change at {got}, figure ~{want}"
        );
    }
    assert!(f(&r, &["route", "return"]) < 0.0);
    assert!(f(&r, &["route", "energy_kwh"]) > 0.0);

    // Figure 4 with deep, each number within 0.005; base + Σ = action to 1e-6.
    for (name, want) in [
        ("base_value", 0.08),
        ("velocity", -0.78),
        ("prev_acceleration", 0.09),
        ("current_speed_limit", 1.45),
    ] {
        let got = if name == "base_value" {
            f(&r, &["deep", "base_value"])
        } else {
            f(&r, &["deep", "shap", name])
        };
        assert!((got - want).abs() <= 0.005, "deep {name}: {got} vs {want}");
    }
    assert!(f(&r, &["deep", "residual"]).abs() < 1e-6);
    // Exact (f64) beside it: additive to 1e-9, the same base value (up to f32 vs f64), the
    // constant features get 0.
    assert!(f(&r, &["exact", "residual"]).abs() < 1e-9);
    assert!((f(&r, &["exact", "base_value"]) - f(&r, &["deep", "base_value"])).abs() < 1e-6);
    assert_eq!(f(&r, &["exact", "shap", "energy_factor"]), 0.0);
    assert_eq!(f(&r, &["exact", "shap", "future_distance_2"]), 0.0);
    assert!((f(&r, &["exact", "action"]) - f(&r, &["deep", "action"])).abs() < 1e-6);
    // The enumeration left the two constant features out: 2^6 coalitions.
    assert_eq!(r["timing"]["varying_features"], 6);
    assert_eq!(r["timing"]["background_rows"], steps);

    // Every logged state explained by both methods, additive.
    for method in ["deep", "exact"] {
        let text = std::fs::read_to_string(out.join(format!("shap_{method}.csv"))).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let res = header.iter().position(|h| *h == "residual").unwrap();
        let rows: Vec<f64> = lines
            .map(|l| l.split(',').nth(res).unwrap().parse().unwrap())
            .collect();
        assert_eq!(rows.len() as u64, steps);
        let worst = rows.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        let bar = if method == "exact" { 1e-9 } else { 1e-5 };
        assert!(worst < bar, "{method}: max residual {worst}");
    }

    // Figure 5 for both methods: red and blue SHAP colours in the feature panels, and the two
    // methods' diagrams differ.
    for method in ["deep", "exact"] {
        for fig in ["rl_shap", "breakdown", "course"] {
            assert!(out.join(method).join(format!("{fig}.png")).is_file());
        }
        let (red, blue) = shap_colours(&out.join(method).join("rl_shap.png"));
        assert!(red > 500 && blue > 500, "{method}: red {red}, blue {blue}");
    }
    assert_ne!(
        std::fs::read(out.join("deep/rl_shap.png")).unwrap(),
        std::fs::read(out.join("exact/rl_shap.png")).unwrap()
    );

    // The committed background of the paper launch file is this run's logged states. Bit for
    // bit on this machine's kind; the actor's f32 rounding depends on the CPU's GEMM path
    // (AVX-512 or not), which moves the states by ~1e-6, so compare with a tolerance.
    let rows = |text: &str| -> Vec<Vec<f64>> {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let ours = rows(&std::fs::read_to_string(out.join("states.csv")).unwrap());
    let committed = rows(&std::fs::read_to_string(repo("models/paper_route_states.csv")).unwrap());
    assert_eq!(
        ours.len(),
        committed.len(),
        "models/paper_route_states.csv is stale: regenerate it with `rlshap reproduce-paper`"
    );
    for (i, (a, b)) in ours.iter().zip(&committed).enumerate() {
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() < 1e-4,
                "state {i}: {x} vs committed {y}: regenerate models/paper_route_states.csv"
            );
        }
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = |args: &[&str]| {
        let mut all = vec!["reproduce-paper", "--out", out.to_str().unwrap()];
        all.extend_from_slice(args);
        rlshap(&all)
    };
    let r = o(&["--index", "5000"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("--index 5000"), "{}", stderr(&r));
    assert!(!out.exists(), "nothing is written on bad input");

    let r = o(&["--model", "/nonexistent/actor.safetensors"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("/nonexistent/actor.safetensors"));

    // A model asking for a feature the simulator does not have.
    let mut m = ActorModel::load(&repo("models/paper_ddpg_actor.safetensors")).unwrap();
    m.feature_names[7] = "tyre_pressure".into();
    let path = dir.path().join("odd.safetensors");
    m.save(&path).unwrap();
    let r = o(&["--model", path.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    let e = stderr(&r);
    assert!(
        e.contains("odd.safetensors") && e.contains("tyre_pressure"),
        "{e}"
    );

    let r = o(&["--threads", "0"]);
    assert_eq!(r.status.code(), Some(2));
    let r = o(&["--bogus"]);
    assert_eq!(r.status.code(), Some(2));
}
