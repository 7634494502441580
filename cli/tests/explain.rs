//! `rlshap explain` end to end: the binary on real files — the paper's actor on its own route,
//! a 7-input actor on feature CSVs, and bad input.

#![allow(clippy::unwrap_used)]

use nalgebra::{DMatrix, DVector};
use rlshap_nn::{Activation, ActorModel, Layer, Mlp};
use rlshap_sim::{Env, EnvConfig, Track, ACTOR_FEATURES};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod common;
use common::{repo, rlshap, stderr};

fn paper_model() -> PathBuf {
    repo("models/paper_ddpg_actor.safetensors")
}

/// A parsed output CSV: header and numeric rows.
fn table(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

/// The paper actor driven on the notebook's route; the logged state is the one after each step.
fn paper_route_states(model: &ActorModel) -> Vec<[f64; 8]> {
    let mut env = Env::fixed(Track::preset("paper").unwrap(), EnvConfig::default());
    let mut obs = env.reset();
    let mut log = Vec::new();
    loop {
        let s = env.step(model.act(&obs.raw));
        log.push(s.obs.raw);
        obs = s.obs;
        if s.terminated || s.truncated {
            break;
        }
    }
    log
}

fn features_csv(names: &[String], rows: &[[f64; 8]]) -> String {
    let mut s = names.join(",") + "\n";
    for r in rows {
        let v: Vec<String> = r[..names.len()].iter().map(|x| x.to_string()).collect();
        s += &(v.join(",") + "\n");
    }
    s
}

#[test]
fn deep_on_the_paper_actor_reproduces_figure_4() {
    let model = ActorModel::load(&paper_model()).unwrap();
    let log = paper_route_states(&model);
    assert!(log.len() > 800);
    let dir = tempfile::tempdir().unwrap();
    let bg = dir.path().join("route.csv");
    std::fs::write(&bg, features_csv(&model.feature_names, &log)).unwrap();
    let one = dir.path().join("state270.csv");
    std::fs::write(&one, features_csv(&model.feature_names, &log[270..271])).unwrap();
    let out = dir.path().join("shap.csv");
    let o = rlshap(&[
        "explain",
        "--model",
        paper_model().to_str().unwrap(),
        "--states",
        one.to_str().unwrap(),
        "--background",
        bg.to_str().unwrap(),
        "--method",
        "deep",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, rows) = table(&std::fs::read_to_string(&out).unwrap());
    let r = &rows[0];
    // The paper: base 0.08, velocity −0.78, previous acceleration +0.09, current limit +1.45.
    for (name, want) in [
        ("base_value", 0.08),
        ("shap_velocity", -0.78),
        ("shap_prev_acceleration", 0.09),
        ("shap_current_speed_limit", 1.45),
    ] {
        let got = r[col(&h, name)];
        assert!(
            (got - want).abs() < 0.006,
            "{name}: {got} vs the paper's {want}"
        );
    }
    assert_eq!(r[col(&h, "shap_energy_factor")], 0.0);
    assert!(r[col(&h, "residual")].abs() < 1e-5);
    assert!((r[col(&h, "action")] - model.act(&log[270])).abs() < 1e-12);
}

#[test]
fn deep_vs_exact_on_the_paper_actor() {
    // Every 20th state of the paper route against the whole route as background.
    let model = ActorModel::load(&paper_model()).unwrap();
    let log = paper_route_states(&model);
    let dir = tempfile::tempdir().unwrap();
    let bg = dir.path().join("route.csv");
    std::fs::write(&bg, features_csv(&model.feature_names, &log)).unwrap();
    let some: Vec<[f64; 8]> = log.iter().step_by(20).copied().collect();
    let states = dir.path().join("states.csv");
    std::fs::write(&states, features_csv(&model.feature_names, &some)).unwrap();
    let run = |method: &str| {
        let out = dir.path().join(format!("{method}.csv"));
        let o = rlshap(&[
            "explain",
            "--model",
            paper_model().to_str().unwrap(),
            "--states",
            states.to_str().unwrap(),
            "--background",
            bg.to_str().unwrap(),
            "--method",
            method,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{method}: {}", stderr(&o));
        table(&std::fs::read_to_string(&out).unwrap())
    };
    let (h, deep) = run("deep");
    let (_, exact) = run("exact");
    let shap: Vec<usize> = (0..h.len())
        .filter(|&i| h[i].starts_with("shap_"))
        .collect();
    let (mut gap, mut size, mut top, mut sign, mut big) = (0.0, 0.0, 0, 0, 0);
    for (d, e) in deep.iter().zip(&exact) {
        assert!(d[col(&h, "residual")].abs() < 1e-5);
        assert!(e[col(&h, "residual")].abs() < 1e-12);
        assert!((d[col(&h, "base_value")] - e[col(&h, "base_value")]).abs() < 1e-12);
        for &i in &shap {
            gap += (d[i] - e[i]).abs();
            size += e[i].abs();
            if e[i].abs() > 0.05 {
                big += 1;
                sign += usize::from((d[i] > 0.0) == (e[i] > 0.0));
            }
        }
        let arg = |r: &[f64]| {
            *shap
                .iter()
                .max_by(|&&a, &&b| r[a].abs().total_cmp(&r[b].abs()))
                .unwrap()
        };
        top += usize::from(arg(d) == arg(e));
    }
    let n = deep.len();
    eprintln!(
        "paper actor, {n} states, K = {}: mean |deep − exact| = {:.4}, mean |exact| = {:.4}, \
         top feature agrees {top}/{n}, sign agrees {sign}/{big} where |exact| > 0.05",
        log.len(),
        gap / (n * shap.len()) as f64,
        size / (n * shap.len()) as f64
    );
    // DeepSHAP approximates the interventional values only roughly on this actor (the whole
    // route measured: mean gap ≈ 50 % of the mean |φ|, top feature 82 %, signs 95 %).
    assert!(gap < 0.7 * size);
    assert!(top * 10 >= n * 7);
    assert!(sign * 100 >= big * 85);
}

#[test]
fn exact_on_a_rollout_csv_with_a_kmeans_background() {
    let dir = tempfile::tempdir().unwrap();
    let route = dir.path().join("route.csv");
    let o = rlshap(&[
        "rollout",
        "--preset",
        "paper",
        "--constant",
        "0.5",
        "--out",
        route.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let n_states = std::fs::read_to_string(&route).unwrap().lines().count() - 1;
    let out = dir.path().join("shap.csv");
    let o = rlshap(&[
        "explain",
        "--model",
        paper_model().to_str().unwrap(),
        "--states",
        route.to_str().unwrap(),
        "--kmeans",
        "16",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("background K = 16"), "{}", stderr(&o));
    let model = ActorModel::load(&paper_model()).unwrap();
    let (h, rows) = table(&std::fs::read_to_string(&out).unwrap());
    assert_eq!(rows.len(), n_states);
    assert_eq!(h.len(), 8 + 2 + 8 + 1);
    assert_eq!(h[0], "velocity");
    assert_eq!(h[8], "action");
    assert_eq!(h[10], "shap_velocity");
    assert_eq!(h[18], "residual");
    for r in &rows {
        assert!(r[18].abs() <= 1e-6, "f32 residual {}", r[18]);
        assert!((r[8] - model.act(&r[..8])).abs() < 1e-12);
        assert_eq!(r[17], 0.0, "energy_factor is constant");
    }
}

/// A 7-input actor with random weights (the paper's seven features), saved to `dir`.
fn seven_input_model(dir: &Path) -> (PathBuf, ActorModel) {
    let mut seed = 12345u64;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.6
    };
    let mut layer = |o: usize, i: usize, act| Layer {
        weight: DMatrix::from_fn(o, i, |_, _| next()),
        bias: DVector::from_fn(o, |_, _| next() * 0.1),
        activation: act,
    };
    let actor = Mlp {
        layers: vec![
            layer(16, 7, Activation::Relu),
            layer(16, 16, Activation::Relu),
            layer(1, 16, Activation::Tanh),
        ],
    };
    let model = ActorModel {
        actor,
        feature_names: ACTOR_FEATURES
            .iter()
            .map(|f| f.name().to_string())
            .collect(),
        input_min: ACTOR_FEATURES.iter().map(|f| f.bounds().0).collect(),
        input_max: ACTOR_FEATURES.iter().map(|f| f.bounds().1).collect(),
        background: None,
        metadata: BTreeMap::new(),
        clip_appended: false,
        onnx: None,
    };
    let path = dir.join("actor7.safetensors");
    model.save(&path).unwrap();
    (path, model)
}

#[test]
fn every_method_on_feature_csvs_with_a_weighted_background() {
    let dir = tempfile::tempdir().unwrap();
    let (model_path, _) = seven_input_model(dir.path());
    // Columns in another order, simulator (rollout) names mixed with the paper's.
    let states = dir.path().join("states.csv");
    std::fs::write(
        &states,
        "future_distance_2,velocity,prev_acceleration,current_limit,future_limit_1,\
         future_speed_limit_2,future_distance_1\n\
         150,12.5,0.4,13.9,13.9,22.2,80\n\
         35,30.1,-1.2,33.3,11.1,11.1,20\n\
         150,0,0,13.9,13.9,13.9,150\n",
    )
    .unwrap();
    let bg = dir.path().join("bg.csv");
    std::fs::write(
        &bg,
        "velocity,prev_acceleration,current_speed_limit,future_speed_limit_1,\
         future_speed_limit_2,future_distance_1,future_distance_2,weight\n\
         10,0.5,13.9,13.9,33.3,120,150,1\n\
         25,-0.5,33.3,11.1,11.1,40,150,2\n\
         5,1.5,13.9,13.9,13.9,150,150,0.5\n\
         33,0,33.3,33.3,11.1,10,60,1\n",
    )
    .unwrap();
    let run = |method: &str, precision: &str| -> (Vec<String>, Vec<Vec<f64>>) {
        let out = dir.path().join(format!("{method}_{precision}.csv"));
        let o = rlshap(&[
            "explain",
            "--model",
            model_path.to_str().unwrap(),
            "--states",
            states.to_str().unwrap(),
            "--background",
            bg.to_str().unwrap(),
            "--method",
            method,
            "--precision",
            precision,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{method}: {}", stderr(&o));
        table(&std::fs::read_to_string(&out).unwrap())
    };
    let (h, exact) = run("exact", "f64");
    assert_eq!(h[0], "velocity");
    assert_eq!(h[7], "action");
    assert_eq!(h[9], "shap_velocity");
    assert_eq!(h[16], "residual");
    // Raw values come back in the model's order.
    assert_eq!(exact[1][..7], [30.1, -1.2, 33.3, 11.1, 11.1, 20.0, 35.0]);
    // The weighted base value is the same for every state and method.
    let base = exact[0][8];
    let (_, kernel) = run("kernel", "f64");
    let (_, deep) = run("deep", "f64");
    let (_, baseline) = run("baseline", "f64");
    let (_, exact32) = run("exact", "f32");
    for i in 0..3 {
        assert!(exact[i][16].abs() <= 1e-10);
        assert!(exact32[i][16].abs() <= 1e-6);
        assert_eq!(exact[i][8], base);
        assert_eq!(kernel[i][8], base);
        assert!((deep[i][8] - base).abs() <= 1e-12);
        assert!(deep[i][16].abs() <= 1e-10);
        assert!(baseline[i][16].abs() <= 1e-10);
        for j in 9..16 {
            assert!((kernel[i][j] - exact[i][j]).abs() <= 1e-9, "kernel = exact");
            assert!((exact32[i][j] - exact[i][j]).abs() <= 1e-4);
        }
    }
    // The baseline's reference (the weighted mean) differs from the base value's background.
    assert_ne!(baseline[0][8], base);
}

/// Runs `explain` that must fail with exit code 2, a one-line error containing `needle`, and no
/// output file.
fn fails(dir: &Path, args: &[&str], needle: &str) {
    let out = dir.join("out.csv");
    let mut full: Vec<&str> = vec!["explain"];
    full.extend_from_slice(args);
    full.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let o = rlshap(&full);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "args {args:?}: {err}");
    assert!(err.contains(needle), "'{needle}' missing in: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one-line error: {err}");
    assert!(!out.exists(), "an output file was written");
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, good_model) = seven_input_model(d);
    let model = model.to_str().unwrap().to_string();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let header = "velocity,prev_acceleration,current_speed_limit,future_speed_limit_1,\
                  future_speed_limit_2,future_distance_1,future_distance_2";
    let good = write(
        "good.csv",
        &format!("{header}\n10,0,13.9,13.9,13.9,150,150\n"),
    );
    let nan = write(
        "nan.csv",
        &format!("{header}\n10,NaN,13.9,13.9,13.9,150,150\n"),
    );
    let inf = write(
        "inf.csv",
        &format!("{header}\n10,0,inf,13.9,13.9,150,150\n"),
    );
    let short = write("short.csv", &format!("{header}\n10,0,13.9,13.9,13.9,150\n"));
    let unknown = write(
        "unknown.csv",
        &format!("{header},speed\n10,0,13.9,13.9,13.9,150,150,3\n"),
    );
    let missing = write("missing.csv", "velocity,prev_acceleration\n1,2\n");
    let empty_bg = write("empty_bg.csv", &format!("{header}\n"));
    let zero_w = write(
        "zero_w.csv",
        &format!("{header},weight\n10,0,13.9,13.9,13.9,150,150,0\n"),
    );
    let m = model.as_str();
    fails(
        d,
        &["--model", m, "--states", &nan],
        "line 2, column 'prev_acceleration': NaN",
    );
    fails(d, &["--model", m, "--states", &inf], "not finite");
    fails(
        d,
        &["--model", m, "--states", &short],
        "line 2: 6 fields, the header has 7",
    );
    fails(
        d,
        &["--model", m, "--states", &unknown],
        "unknown column 'speed'",
    );
    fails(
        d,
        &["--model", m, "--states", &missing],
        "no column for model input",
    );
    fails(
        d,
        &["--model", m, "--states", &good, "--background", &empty_bg],
        "no data rows",
    );
    fails(
        d,
        &["--model", m, "--states", &good, "--background", &zero_w],
        "weights sum to 0",
    );
    fails(
        d,
        &["--model", m, "--states", &good, "--kmeans", "0"],
        "invalid value '0' for '--kmeans",
    );
    fails(
        d,
        &["--model", m, "--states", &good, "--method", "lime"],
        "invalid value 'lime' for '--method",
    );
    fails(
        d,
        &[
            "--model",
            m,
            "--states",
            &good,
            "--method",
            "kernel",
            "--samples",
            "0",
        ],
        "invalid value '0' for '--samples",
    );
    fails(
        d,
        &[
            "--model",
            m,
            "--states",
            &d.join("nope.csv").to_string_lossy(),
        ],
        "nope.csv",
    );
    // A model file whose actor takes 8 inputs but names 7 features.
    let mut eight = good_model.clone();
    let l1 = &eight.actor.layers[0];
    eight.actor.layers[0].weight = l1.weight.clone().insert_column(7, 0.1);
    eight.feature_names.push("energy_factor".into());
    eight.input_min.push(0.0);
    eight.input_max.push(5.0);
    let bytes = eight.to_bytes().unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header_json = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    let patched = header_json.replacen(",\\\"energy_factor\\\"", "", 1);
    assert_ne!(
        patched, header_json,
        "the feature list was not found in the header"
    );
    let mut file = (patched.len() as u64).to_le_bytes().to_vec();
    file.extend_from_slice(patched.as_bytes());
    file.extend_from_slice(&bytes[8 + n..]);
    let bad_model = d.join("bad_model.safetensors");
    std::fs::write(&bad_model, file).unwrap();
    fails(
        d,
        &["--model", bad_model.to_str().unwrap(), "--states", &good],
        "feature_names has 7 names but the actor has 8 inputs",
    );
}

/// `--compare exact`: the fidelity table of deep against exact on the paper actor's logged
/// route (every 20th state, a 10-centroid background), and `--method amortized` with the
/// committed file of the shipped actor, which refuses another background.
#[test]
fn compare_prints_the_fidelity_table_and_amortized_explains() {
    let model = ActorModel::load(&paper_model()).unwrap();
    let rows: Vec<[f64; 8]> = paper_route_states(&model).into_iter().step_by(20).collect();
    let dir = tempfile::tempdir().unwrap();
    let states = dir.path().join("states.csv");
    std::fs::write(&states, features_csv(&model.feature_names, &rows)).unwrap();
    let json = dir.path().join("cmp.json");
    let s = states.to_str().unwrap();
    let o = rlshap(&[
        "explain",
        "--model",
        paper_model().to_str().unwrap(),
        "--states",
        s,
        "--kmeans",
        "10",
        "--method",
        "deep",
        "--compare",
        "exact",
        "--worst",
        "2",
        "--compare-json",
        json.to_str().unwrap(),
        "--out",
        dir.path().join("deep.csv").to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("deep against exact"), "{err}");
    assert!(err.contains("top feature agrees"), "{err}");
    assert_eq!(err.matches("worst: state").count(), 2, "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["method"], "deep");
    assert_eq!(v["reference"], "exact");
    assert_eq!(v["n_states"].as_u64().unwrap() as usize, rows.len());
    let mean = v["mean_abs_diff"].as_f64().unwrap();
    assert!(mean > 0.0 && mean < 0.5, "{mean}");
    assert_eq!(v["features"].as_array().unwrap().len(), 8);

    // The shipped actor (7 inputs) with its committed amortized explainer, against exact.
    let shipped = repo("models/ddpg_longicontrol.safetensors");
    let names7 = ActorModel::load(&shipped).unwrap().feature_names;
    let states7 = dir.path().join("states7.csv");
    std::fs::write(&states7, features_csv(&names7, &rows)).unwrap();
    let s = states7.to_str().unwrap();
    let o = rlshap(&[
        "explain",
        "--model",
        shipped.to_str().unwrap(),
        "--states",
        s,
        "--method",
        "amortized",
        "--compare",
        "exact",
        "--threads",
        "1",
        "--out",
        dir.path().join("am.csv").to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("amortized against exact"), "{err}");
    // Against another background the file is refused with exit code 2, naming the problem.
    let o = rlshap(&[
        "explain",
        "--model",
        shipped.to_str().unwrap(),
        "--states",
        s,
        "--kmeans",
        "10",
        "--method",
        "amortized",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("background"), "{}", stderr(&o));
}
