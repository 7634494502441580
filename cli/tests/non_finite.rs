//! Inputs that used to give NaN or infinity with exit 0 are errors now (exit 2, one line
//! naming the file and the row or field): a state beyond f32 range for `explain`, a track
//! limit of 5e-324 m/s for `rollout`, model bounds that overflow f32 for `eval`.
#![allow(clippy::unwrap_used)]

mod common;
use common::{repo, rlshap, stderr};

fn rejected(args: &[&str], file: &str, what: &str) {
    let o = rlshap(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(o.stdout.is_empty(), "{args:?}: nothing on stdout");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(file) && err.contains(what), "{err}");
}

#[test]
fn non_finite_inputs_and_results_are_errors() {
    let p = |s: &str| repo(s).display().to_string();
    let model = p("models/ddpg_longicontrol.safetensors");
    let states = p("tests/regressions/states/value_beyond_f32.csv");
    rejected(
        &["explain", "--model", &model, "--states", &states],
        &states,
        "line 2, column 'velocity': 1e39 cannot be represented in f32",
    );
    let track = p("tests/regressions/tracks/limit_5e-324.json");
    rejected(
        &["rollout", "--track", &track, "--constant", "0.5"],
        &track,
        "outside 1–250 km/h",
    );
    for m in ["input_max_1e-40", "bounds_1e308"] {
        let f = p(&format!("tests/regressions/models/{m}.safetensors"));
        rejected(
            &["eval", &f, "--preset", "paper"],
            &f,
            "outside the sane range",
        );
    }
}
