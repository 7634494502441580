//! Replays the reference trajectories of the original environment (`tests/data/`, copied from
//! the original gym_longicontrol runs) through the same code path as `rlshap rollout`
//! (`rollout` + `Rollout::write_csv`) and compares every column.

#![allow(clippy::unwrap_used)]

use rlshap_sim::{rollout, Env, EnvConfig, Track, TrackRng, CSV_COLUMNS};
use std::path::PathBuf;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn read(name: &str) -> String {
    std::fs::read_to_string(data(name)).unwrap()
}

fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

/// Per-column tolerance: kinematics and table lookups 1e-9, power/energy/reward 1e-7
/// (relative for values above 1).
fn tolerance(col: &str) -> f64 {
    if col.starts_with("power")
        || col.starts_with("energy")
        || col.starts_with("r_")
        || col == "reward"
    {
        1e-7
    } else {
        1e-9
    }
}

fn replay(csv: &str, track: &str, action: impl Fn(usize) -> f64) {
    let track = Track::from_json_str(&read(track)).unwrap();
    let mut env = Env::fixed(track, EnvConfig::default());
    let r = rollout(&mut env, (0..).map(action));
    let mut ours = Vec::new();
    r.write_csv(&mut ours).unwrap();
    let (h_ours, rows_ours) = parse_csv(std::str::from_utf8(&ours).unwrap());
    let (h_ref, rows_ref) = parse_csv(&read(csv));
    assert_eq!(h_ours, h_ref, "column names");
    assert_eq!(h_ours, CSV_COLUMNS);
    assert_eq!(rows_ours.len(), rows_ref.len(), "{csv}: number of rows");
    let (mut exact, mut total) = (0usize, 0usize);
    let mut worst = (0.0f64, String::new());
    for (k, (a, b)) in rows_ours.iter().zip(&rows_ref).enumerate() {
        for ((col, x), y) in h_ref.iter().zip(a).zip(b) {
            total += 1;
            if x == y {
                exact += 1;
                continue;
            }
            assert!(
                !x.is_empty() && !y.is_empty(),
                "{csv} row {k} {col}: '{x}' vs '{y}'"
            );
            let (xv, yv): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            let err = (xv - yv).abs() / yv.abs().max(1.0);
            assert!(
                err <= tolerance(col),
                "{csv} row {k} {col}: ours {x}, reference {y} (error {err:e})"
            );
            if err > worst.0 {
                worst = (err, format!("row {k} {col}"));
            }
        }
    }
    println!(
        "{csv}: {exact}/{total} fields textually identical; largest relative error {:e} at {}",
        worst.0, worst.1
    );
    assert!(r.finished() && r.steps.last().unwrap().terminated);
}

#[test]
fn reference_1_stochastic_seed42() {
    replay(
        "ref1_stochastic_seed42.csv",
        "ref1_stochastic_seed42_track.json",
        |k| 0.3 + 0.7 * (0.05 * k as f64).sin(),
    );
}

#[test]
fn reference_2_stochastic_seed5() {
    replay(
        "ref2_stochastic_seed5.csv",
        "ref2_stochastic_seed5_track.json",
        |k| 0.6 * (0.031 * k as f64).sin() + 0.45 * (0.11 * k as f64).cos() + 0.1,
    );
}

#[test]
fn reference_3_deterministic() {
    replay(
        "ref3_deterministic.csv",
        "ref3_deterministic_track.json",
        |k| 1.5 * (0.02 * k as f64).sin() + 0.2,
    );
    // The reference's deterministic track is the `original` preset.
    let preset = Track::preset("original").unwrap();
    assert_eq!(
        Track::from_json_str(&read("ref3_deterministic_track.json")).unwrap(),
        preset
    );
}

#[test]
fn random_tracks_match_the_original_generator() {
    let v: serde_json::Value =
        serde_json::from_str(&read("stochastic_tracks_seed0-19.json")).unwrap();
    let tracks = v["tracks"].as_array().unwrap();
    assert_eq!(tracks.len(), 20);
    for t in tracks {
        let seed = t["seed"].as_u64().unwrap();
        let mut rng = TrackRng::from_seed(seed);
        let mut env = Env::random(seed, EnvConfig::default());
        for ep in t["episodes_after_seed"].as_array().unwrap() {
            let want_pos: Vec<f64> = ep["positions_m"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let want_lim: Vec<u32> = ep["limits_km_h"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as u32)
                .collect();
            let (pos, lim) = rng.draw();
            assert_eq!((&pos, &lim), (&want_pos, &want_lim), "seed {seed}");
            env.reset();
            assert_eq!(env.track(), &Track::from_drawn(want_pos, &want_lim));
        }
    }
}

#[test]
fn reference_tracks_are_drawn_by_their_seeds() {
    for (seed, file) in [
        (42, "ref1_stochastic_seed42_track.json"),
        (5, "ref2_stochastic_seed5_track.json"),
    ] {
        let mut env = Env::random(seed, EnvConfig::default());
        env.reset();
        assert_eq!(
            env.track(),
            &Track::from_json_str(&read(file)).unwrap(),
            "seed {seed}"
        );
    }
}

#[test]
fn accel_tables_match_reference() {
    let v: serde_json::Value =
        serde_json::from_str(include_str!("../data/power_model_bmw_i3.json")).unwrap();
    let t = &v["accel_tables"];
    let tables = rlshap_sim::AccelTables::bmw_i3();
    for (key, ours) in [
        ("a_max_m_s2", &tables.a_max),
        ("a_min_m_s2", &tables.a_min),
        ("a_zero_m_s2", &tables.a_zero),
    ] {
        let want: Vec<f64> = t[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(&want[..], &ours[..], "{key}");
    }
}
