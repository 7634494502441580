//! `rlshap rollout` end to end: the binary on real files, good and bad.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

mod common;
use common::{repo, rlshap, stderr};

fn reference(name: &str) -> PathBuf {
    repo("core/sim/tests/data").join(name)
}

/// Runs a rollout that must fail with exit code 2, a one-line error containing `needles`, and no
/// output file.
fn fails(dir: &Path, args: &[&str], needles: &[&str]) {
    let out = dir.join("out.csv");
    let mut full: Vec<&str> = vec!["rollout"];
    full.extend_from_slice(args);
    let out_s = out.to_str().unwrap();
    full.extend_from_slice(&["--out", out_s]);
    let o = rlshap(&full);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "args {args:?}: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "one-line error expected: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "'{n}' missing in: {err}");
    }
    assert!(!out.exists(), "a partial CSV was left behind");
    assert_eq!(
        std::fs::read_dir(dir).unwrap().count(),
        count_inputs(dir),
        "stray files"
    );
}

fn count_inputs(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            !n.to_string_lossy().starts_with('.') && n != "out.csv"
        })
        .count()
}

#[test]
fn replays_reference_3_like_the_original() {
    let dir = tempfile::tempdir().unwrap();
    let actions: String = (0..600)
        .map(|k| format!("{}\n", 1.5 * (0.02 * k as f64).sin() + 0.2))
        .collect();
    let apath = dir.path().join("actions.txt");
    std::fs::write(&apath, actions).unwrap();
    let out = dir.path().join("r.csv");
    let o = rlshap(&[
        "rollout",
        "--track",
        reference("ref3_deterministic_track.json").to_str().unwrap(),
        "--actions",
        apath.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("496 steps"), "{}", stderr(&o));
    let ours = std::fs::read_to_string(&out).unwrap();
    let want = std::fs::read_to_string(reference("ref3_deterministic.csv")).unwrap();
    assert_eq!(ours.lines().count(), want.lines().count());
    assert_eq!(ours.lines().next(), want.lines().next());
    // Kinematic columns are bit-identical text.
    for (a, b) in ours.lines().zip(want.lines()).skip(1) {
        let (a, b): (Vec<&str>, Vec<&str>) = (a.split(',').collect(), b.split(',').collect());
        assert_eq!(a[..12], b[..12]);
    }
}

#[test]
fn presets_seeds_and_constant_actions() {
    let o = rlshap(&["rollout", "--preset", "paper", "--constant", "0.4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = String::from_utf8(o.stdout.clone()).unwrap();
    assert!(csv.lines().count() > 100);
    assert!(stderr(&o).contains("route finished"));
    // Same seed, same CSV; episodes differ.
    let a = rlshap(&["rollout", "--seed", "42", "--constant", "-0.5"]).stdout;
    let b = rlshap(&["rollout", "--seed", "42", "--constant", "-0.5"]).stdout;
    let c = rlshap(&[
        "rollout",
        "--seed",
        "42",
        "--episode",
        "1",
        "--constant",
        "-0.5",
    ])
    .stdout;
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn bad_input_gets_a_one_line_error_and_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let malformed = write(
        "malformed.json",
        "{\n \"speed_limit_positions_m\": [0.0, 100.0\n",
    );
    let unsorted = write("unsorted.json", "{\n\"speed_limit_positions_m\": [\n0.0,\n300.0,\n200.0],\n\"speed_limits_m_s\": [10, 10, 10]}\n");
    let no_zero = write(
        "nozero.json",
        "{\"speed_limit_positions_m\": [10.0], \"speed_limits_m_s\": [10]}",
    );
    let negative = write(
        "neg.json",
        "{\"speed_limit_positions_m\": [0.0, 50.0],\n\"speed_limits_m_s\": [10, -5]}",
    );
    let zero = write(
        "zero.json",
        "{\"speed_limit_positions_m\": [0.0],\n\"speed_limits_m_s\": [0]}",
    );
    let words = write("words.txt", "0.1\n0.2\nfast\n");
    let nan = write("nan.txt", "0.1\nNaN\n");
    let inf = write("inf.txt", "0.1\n0.2\n0.3\ninf\n");
    let good_actions = write("good.txt", "0.5\n");
    fails(
        d,
        &["--track", &malformed, "--constant", "0"],
        &["malformed.json", "line 3"],
    );
    fails(
        d,
        &["--track", &unsorted, "--constant", "0"],
        &["unsorted.json", "line 5", "increasing"],
    );
    fails(
        d,
        &["--track", &no_zero, "--constant", "0"],
        &["nozero.json", "0 m"],
    );
    fails(
        d,
        &["--track", &negative, "--constant", "0"],
        &["neg.json", "line 2", "-5"],
    );
    fails(
        d,
        &["--track", &zero, "--constant", "0"],
        &["zero.json", "line 2", "positive"],
    );
    fails(
        d,
        &["--preset", "paper", "--actions", &words],
        &["words.txt", "line 3", "fast"],
    );
    fails(
        d,
        &["--preset", "paper", "--actions", &nan],
        &["nan.txt", "line 2", "finite"],
    );
    fails(
        d,
        &["--preset", "paper", "--actions", &inf],
        &["inf.txt", "line 4", "finite"],
    );
    let missing = d.join("missing.json");
    fails(
        d,
        &[
            "--track",
            missing.to_str().unwrap(),
            "--actions",
            &good_actions,
        ],
        &["missing.json"],
    );
    fails(
        d,
        &["--preset", "autobahn", "--constant", "0"],
        &["autobahn"],
    );
    fails(d, &["--preset", "paper", "--constant", "NaN"], &["finite"]);
    // Unknown flags are rejected by the parser with exit code 2.
    let o = rlshap(&[
        "rollout",
        "--preset",
        "paper",
        "--constant",
        "0",
        "--frobnicate",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--frobnicate"));
}
