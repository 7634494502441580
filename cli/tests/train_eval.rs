//! `rlshap train` and `rlshap eval` end to end on a tiny configuration, and their errors.

#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::{rlshap_in as rlshap, stderr};

const TINY: &str = "[agent]\nactor_hidden = [16, 16]\ncritic_hidden = [16, 16]\nactor_lr = 1e-4\n\
[train]\ntotal_steps = 1500\nwarmup_steps = 300\neval_every = 500\neval_episodes = 1\n\
checkpoint_every = 1000\nbackground_states = 10\n";

#[test]
fn train_resume_and_eval() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("tiny.toml"), TINY).unwrap();
    let o = rlshap(
        &[
            "train",
            "--config",
            "tiny.toml",
            "--out",
            "models/tiny.safetensors",
            "--seed",
            "3",
            "--no-progress",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(d.join("models/tiny.safetensors").exists());
    let csv = std::fs::read_to_string(d.join("runs/tiny/curve.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
    assert!(csv.starts_with("step,episodes,eval_mean_return"));
    let png = std::fs::read(d.join("runs/tiny/curve.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let ck = d.join("runs/tiny/checkpoint.safetensors");
    assert!(ck.exists());

    // Resume to 2000 steps.
    let o = rlshap(
        &[
            "train",
            "--resume",
            "runs/tiny/checkpoint.safetensors",
            "--out",
            "models/tiny.safetensors",
            "--steps",
            "2000",
            "--no-progress",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(d.join("runs/tiny/curve.csv")).unwrap();
    assert!(csv.lines().last().unwrap().starts_with("2000,"), "{csv}");
    // A differing config is refused on resume.
    std::fs::write(d.join("other.toml"), TINY.replace("1e-4", "2e-4")).unwrap();
    let o = rlshap(
        &[
            "train",
            "--resume",
            "runs/tiny/checkpoint.safetensors",
            "--config",
            "other.toml",
            "--out",
            "models/tiny.safetensors",
            "--steps",
            "3000",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("other.toml"), "{}", stderr(&o));

    // Evaluation: table and JSON.
    let o = rlshap(&["eval", "models/tiny.safetensors"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("mean") && table.lines().count() >= 12,
        "{table}"
    );
    let o = rlshap(
        &[
            "eval",
            "models/tiny.safetensors",
            "--json",
            "--episodes",
            "3",
            "--seed",
            "5",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(v["episodes"].as_array().unwrap().len(), 3);
    assert!(v["mean_return"].as_f64().unwrap() < 0.0);
    for k in [
        "mean_energy_kwh",
        "mean_energy_kwh_per_km",
        "mean_over_limit_share",
        "mean_abs_jerk",
        "mean_travel_time_s",
    ] {
        assert!(v[k].is_number(), "{k}");
    }
    let o = rlshap(
        &[
            "eval",
            "models/tiny.safetensors",
            "--json",
            "--preset",
            "paper",
        ],
        d,
    );
    let out = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(v["episodes"].as_array().unwrap().len(), 1);
}

#[test]
fn eval_of_the_paper_actor_follows_the_original_protocol() {
    let model =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/paper_ddpg_actor.safetensors");
    let o = rlshap(&["eval", model.to_str().unwrap(), "--json"], Path::new("."));
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(v["episodes"].as_array().unwrap().len(), 10);
    assert_eq!(v["finished_share"].as_f64().unwrap(), 1.0);
    let r = v["mean_return"].as_f64().unwrap();
    assert!((r - -204.97).abs() < 0.01, "{r}");
}

#[test]
fn bad_inputs_are_clear_errors_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = rlshap(&["eval", "missing.safetensors"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("missing.safetensors"), "{}", stderr(&o));

    let paper = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/paper_ddpg_actor.safetensors"),
    )
    .unwrap();
    std::fs::write(d.join("cut.safetensors"), &paper[..1000]).unwrap();
    let o = rlshap(&["eval", "cut.safetensors"], d);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("cut.safetensors") && e.contains("not a valid safetensors"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");

    std::fs::write(d.join("bad.toml"), "[agent]\nactor_learning_rate = 1e-4\n").unwrap();
    let o = rlshap(
        &["train", "--config", "bad.toml", "--out", "m.safetensors"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("bad.toml") && e.contains("actor_learning_rate"),
        "{e}"
    );

    let o = rlshap(
        &["train", "--config", "nope.toml", "--out", "m.safetensors"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nope.toml"));

    let o = rlshap(
        &[
            "train",
            "--resume",
            "cut.safetensors",
            "--out",
            "m.safetensors",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cut.safetensors"), "{}", stderr(&o));
}

#[test]
fn shipped_model_beats_the_original_best_and_drives_the_paper_route() {
    let model =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/ddpg_longicontrol.safetensors");
    let m = model.to_str().unwrap();
    let o = rlshap(&["eval", m, "--json"], Path::new("."));
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    let r = v["mean_return"].as_f64().unwrap();
    assert!(r > -116.7, "{r}");
    assert_eq!(v["finished_share"].as_f64().unwrap(), 1.0);
    let o = rlshap(&["eval", m, "--json", "--preset", "paper"], Path::new("."));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    let e = &v["episodes"][0];
    assert_eq!(e["finished"].as_bool(), Some(true));
    assert!(e["over_limit_share"].as_f64().unwrap() < 0.02, "{e}");
}
