//! `rlshap launch` against Jazzy's launch library: every case of `corpus/cases.json` (launch
//! snippets and the shipped launch files with default, overridden and empty arguments) must give
//! the command lines and environment that Jazzy's launch gave in `corpus/expected.json` (made by
//! `corpus/generate.py` with ros2/launch 3.4.3, see its provenance), or fail where Jazzy fails.
//! Cases marked `rlshap` are ones rlshap refuses on purpose (its range checks).

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

fn load(p: &Path) -> Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn every_case_gives_what_jazzys_launch_gives() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let spec = load(&dir.join("cases.json"));
    let expected = load(&dir.join("expected.json"));
    let env: BTreeMap<String, String> = spec["env"]
        .as_object()
        .expect("env")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_str().expect("env value").to_string()))
        .collect();
    let env_fn = |n: &str| env.get(n).cloned();
    let cases = spec["cases"].as_array().expect("cases");
    let results = expected["results"].as_array().expect("results");
    assert_eq!(
        cases.len(),
        results.len(),
        "expected.json is stale: run generate.py"
    );
    let mut failures = Vec::new();
    for (case, want) in cases.iter().zip(results) {
        let name = case["name"].as_str().expect("name");
        assert_eq!(want["name"].as_str(), Some(name), "expected.json is stale");
        let text = match case["path"].as_str() {
            Some(p) => std::fs::read_to_string(root.join(p)).expect("shipped launch file"),
            None => case["text"].as_str().expect("text").to_string(),
        };
        let args: Vec<(String, String)> = case["args"]
            .as_array()
            .expect("args")
            .iter()
            .map(|a| {
                (
                    a[0].as_str().expect("arg name").to_string(),
                    a[1].as_str().expect("arg value").to_string(),
                )
            })
            .collect();
        let got = rlshap_launch::parse_with_env(&text, &args, &env_fn);
        let refuses = case.get("rlshap").is_some();
        match (want["ok"].as_bool().expect("ok"), refuses, got) {
            (_, true, Err(_)) | (false, false, Err(_)) => {}
            (_, true, Ok(_)) => failures.push(format!("{name}: rlshap should refuse it")),
            (false, false, Ok(f)) => failures.push(format!(
                "{name}: Jazzy fails ({}) but rlshap accepts it: {:?}",
                want["error"],
                f.executables
                    .iter()
                    .map(|e| e.command_line())
                    .collect::<Vec<_>>()
            )),
            (true, false, Err(e)) => {
                failures.push(format!("{name}: Jazzy accepts it, rlshap says: {e}"))
            }
            (true, false, Ok(f)) => {
                let procs = want["processes"].as_array().expect("processes");
                let got: Vec<(Vec<String>, BTreeMap<String, String>)> = f
                    .executables
                    .iter()
                    .map(|e| {
                        (
                            std::iter::once(e.program.clone())
                                .chain(e.args.clone())
                                .collect(),
                            e.env.iter().cloned().collect(),
                        )
                    })
                    .collect();
                let want: Vec<(Vec<String>, BTreeMap<String, String>)> = procs
                    .iter()
                    .map(|p| {
                        (
                            p["cmd"]
                                .as_array()
                                .expect("cmd")
                                .iter()
                                .map(|w| w.as_str().expect("word").to_string())
                                .collect(),
                            p["env"]
                                .as_object()
                                .expect("env")
                                .iter()
                                .map(|(k, v)| (k.clone(), v.as_str().expect("env").to_string()))
                                .collect(),
                        )
                    })
                    .collect();
                if got != want {
                    failures.push(format!("{name}:\n  Jazzy:  {want:?}\n  rlshap: {got:?}"));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases differ:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
