//! ONNX actors through the binaries: `export-onnx`/`import-onnx` round trip, the exported
//! actor in `explain`, `eval` and `reproduce-paper` with the same results as the safetensors
//! file, and every ONNX regression input refused with exit 2 naming the file by every command
//! and node (the nodes fail while loading the model, before any DDS participant exists).

#![allow(clippy::unwrap_used)]

mod common;
use common::{repo, rlshap, stderr};
use std::path::{Path, PathBuf};
use std::process::Command;

fn shipped() -> PathBuf {
    repo("models/ddpg_longicontrol.safetensors")
}

fn export(dir: &Path) -> PathBuf {
    let out = dir.join("shipped.onnx");
    let o = rlshap(&[
        "export-onnx",
        shipped().to_str().unwrap(),
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn export_import_round_trip_and_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let onnx = export(dir.path());
    let back = dir.path().join("back.safetensors");
    let o = rlshap(&[
        "import-onnx",
        onnx.to_str().unwrap(),
        back.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = rlshap_nn::ActorModel::load(&shipped()).unwrap();
    let b = rlshap_nn::ActorModel::load(&back).unwrap();
    assert_eq!(a.actor, b.actor);
    assert_eq!(a.model_id(), b.model_id());

    // eval on the paper route: the same report from either file.
    let eval = |m: &Path| {
        let o = rlshap(&["eval", m.to_str().unwrap(), "--preset", "paper", "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let mut v: serde_json::Value =
            serde_json::from_str(stdout(&o).lines().last().unwrap()).unwrap();
        // The report names the file it was given; everything else must agree.
        v.as_object_mut().unwrap().remove("model");
        v
    };
    assert_eq!(eval(&shipped()), eval(&onnx));

    // explain: identical tables for every method.
    let states = repo("models/paper_route_states.csv");
    let cut = dir.path().join("states.csv");
    let text = std::fs::read_to_string(&states).unwrap();
    // The paper route's states have 8 columns (the paper's actor also reads energy_factor);
    // the shipped actor's are the first 7.
    let head: Vec<String> = text
        .lines()
        .take(6)
        .map(|l| l.split(',').take(7).collect::<Vec<_>>().join(","))
        .collect();
    std::fs::write(&cut, head.join("\n") + "\n").unwrap();
    for method in ["exact", "kernel", "deep", "baseline"] {
        let run = |m: &Path| {
            let o = rlshap(&[
                "explain",
                "--model",
                m.to_str().unwrap(),
                "--states",
                cut.to_str().unwrap(),
                "--method",
                method,
                "--threads",
                "1",
            ]);
            assert!(o.status.success(), "{method}: {}", stderr(&o));
            stdout(&o)
        };
        assert_eq!(run(&shipped()), run(&onnx), "{method}");
    }
}

/// The ONNX regression inputs and what each error must say besides the file name.
fn bad_files() -> Vec<(PathBuf, &'static str)> {
    let d = repo("tests/regressions/onnx");
    vec![
        (d.join("truncated.onnx"), "not a valid ONNX file"),
        (d.join("garbage.onnx"), "not a valid ONNX file"),
        (d.join("input_width_6.onnx"), "[N, 6]"),
        (d.join("two_inputs.onnx"), "2 inputs"),
        (d.join("output_width_2.onnx"), "2 values per state"),
        (d.join("external_data.onnx"), "external file"),
        (
            d.join("no_metadata.onnx"),
            "rlshap.feature_names' is missing",
        ),
        (d.join("nan_weight.onnx"), "NaN"),
        (d.join("does_not_exist.onnx"), "No such file"),
    ]
}

#[test]
fn bad_onnx_files_exit_2_naming_the_file_in_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let states = repo("models/paper_route_states.csv");
    let st = states.to_str().unwrap();
    let out = dir.path().join("x");
    let o = out.to_str().unwrap();
    for (file, needle) in bad_files() {
        let f = file.to_str().unwrap();
        let commands: [Vec<&str>; 5] = [
            vec!["explain", "--model", f, "--states", st],
            vec!["eval", f, "--preset", "paper"],
            vec!["reproduce-paper", "--model", f, "--out", o],
            vec!["export-onnx", f, o],
            vec!["import-onnx", f, o],
        ];
        for args in commands {
            let r = rlshap(&args);
            let err = stderr(&r);
            assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
            assert!(err.contains(f) && err.contains(needle), "{args:?}: {err}");
            assert_eq!(err.trim().lines().count(), 1, "{args:?}: one line: {err}");
            assert!(!err.contains("panicked"), "{args:?}: {err}");
        }
    }
}

#[test]
fn bad_onnx_files_exit_2_naming_the_file_in_every_node() {
    for (file, needle) in bad_files() {
        let f = file.to_str().unwrap();
        for node in ["policy_node", "explainer_node", "monitor_node"] {
            let bin = Path::new(env!("CARGO_BIN_EXE_rlshap")).with_file_name(node);
            let r = Command::new(bin)
                .args(["--model", f])
                .env("ROS_DOMAIN_ID", "97")
                .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
                .output()
                .unwrap();
            let err = stderr(&r);
            assert_eq!(r.status.code(), Some(2), "{node} {f}: {err}");
            assert!(err.contains(f) && err.contains(needle), "{node}: {err}");
            assert!(!err.contains("panicked"), "{node}: {err}");
        }
    }
}
