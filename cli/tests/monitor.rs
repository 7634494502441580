//! The explanation monitor end to end: bad rules files (exit 2 with file:line:col), the
//! shipped rules on the committed paper-route bag, and live (monitor_node over DDS, recorded in
//! the bag) against replay (`rlshap monitor BAG`) event for event with an actor broken on
//! purpose.

#![allow(clippy::unwrap_used)]

mod common;

use common::{repo, rlshap, stderr};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bag() -> String {
    repo("bags/paper_route").display().to_string()
}

#[test]
fn bad_rules_files_exit_2_naming_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let ok = "rules:\n  - id: fast\n    severity: ERROR\n    when: velocity > 30\n    message: m\n";
    let cases = [
        ("unknown_feature", ok.replace("velocity > 30", "velocty > 30"), "4:11", "unknown signal 'velocty'"),
        ("bad_operator", ok.replace("velocity > 30", "always[3](velocity > 30)"), "4:11", "unknown operator 'always'"),
        ("missing_severity", ok.replace("    severity: ERROR\n", ""), "2:7", "missing 'severity'"),
        (
            "cycle",
            format!(
                "{ok}  - id: slow\n    severity: WARN\n    when: rule.fast and velocity < 40\n    message: m\n"
            )
            .replace("velocity > 30", "rule.slow or velocity > 30"),
            "4:11",
            "cycle: fast → slow → fast",
        ),
        ("yaml", ok.replace("message: m", "message: [m"), "6:", ""),
    ];
    for (name, text, at, want) in cases {
        let f = dir.path().join(format!("{name}.yaml"));
        std::fs::write(&f, text).unwrap();
        let o = rlshap(&["monitor", &bag(), "--rules", f.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(&format!("{}:{at}", f.display())),
            "{name}: {err}"
        );
        assert!(err.contains(want), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
    }
    // Not a bag: exit 2 too.
    let o = rlshap(&["monitor", dir.path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// The shipped actor on the paper route (the committed bag): no ERROR rule fires. The route's
/// 120 km/h stretch lies outside the shipped background set (its tracks stop at 100 km/h): the
/// coverage rule says so.
#[test]
fn shipped_actor_on_the_paper_route_fires_no_error_rule() {
    let o = rlshap(&["monitor", &bag(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["records"], 749);
    let events = v["events"].as_array().unwrap();
    assert!(events.iter().all(|e| e["severity"] == "WARN"), "{events:?}");
    let fired: Vec<&str> = events
        .iter()
        .filter(|e| e["kind"] == "fired")
        .map(|e| e["rule"].as_str().unwrap())
        .collect();
    assert_eq!(fired, ["outside_background"]);
    // Every rule reported, with its robustness.
    let rules = v["rules"].as_array().unwrap();
    assert!(rules.len() >= 8 + 6);
    assert!(rules.iter().all(|r| r["margin"].is_number()));
}

/// Live and replay agree: the demo with the "accelerates when fast" actor (velocity column
/// negated) over DDS, monitor_node's events recorded in the bag, equal to `rlshap monitor` on
/// that bag field for field; the speeding rule fires (ERROR) and the command exits 1.
#[test]
fn live_and_replay_agree_event_for_event() {
    let dir = tempfile::tempdir().unwrap();
    let faulty = dir.path().join("faulty");
    let o = rlshap(&[
        "monitor-validate",
        "--write-faulty",
        faulty.to_str().unwrap(),
        "--write-only",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let model = faulty.join("faulty_negate-velocity.safetensors");
    let bag = dir.path().join("bag");
    let log = dir.path().join("launch.log");
    let file = std::fs::File::create(&log).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_rlshap"))
        .args([
            "launch",
            repo("launch_configs/demo.launch.yaml").to_str().unwrap(),
            &format!("model:={}", model.display()),
            &format!("bag:={}", bag.display()),
        ])
        .env("ROS_DOMAIN_ID", "93")
        .env("RLSHAP_LOOPBACK", "1")
        .env("ROS_DISTRO", "jazzy")
        .env("RUST_LOG", "info,rustdds=error,ros2_client=error")
        .stdin(Stdio::null())
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(240) {
            let _ = child.kill();
            panic!(
                "the demo did not finish\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "{text}");
    assert!(
        text.contains("rule speeding_velocity_pushes_up (error) fired"),
        "{text}"
    );

    let o = rlshap(&[
        "monitor",
        bag.to_str().unwrap(),
        "--json",
        "--model",
        model.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("ERROR rules fired: speeding_velocity_pushes_up"));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let replayed = v["events"].as_array().unwrap();
    let live = v["recorded_events"].as_array().unwrap();
    assert!(replayed.len() >= 3, "{replayed:?}");
    assert_eq!(replayed.len(), live.len(), "{replayed:#?}\n{live:#?}");
    for (r, l) in replayed.iter().zip(live) {
        assert_eq!(l["rule_id"], r["rule"]);
        assert_eq!(l["episode"], r["episode"]);
        assert_eq!(l["step"], r["step"]);
        let kind = if r["kind"] == "fired" { 1 } else { 0 };
        let sev = if r["severity"] == "ERROR" { 2 } else { 1 };
        assert_eq!(
            (l["kind"].as_u64(), l["severity"].as_u64()),
            (Some(kind), Some(sev))
        );
        assert_eq!(
            l["margin"].as_f64().unwrap().to_bits(),
            r["margin"].as_f64().unwrap().to_bits()
        );
        assert_eq!(l["message"], r["message"]);
        assert_eq!(l["features"], r["features"]);
        let stamp = l["header"]["stamp"]["sec"].as_f64().unwrap()
            + l["header"]["stamp"]["nanosec"].as_f64().unwrap() * 1e-9;
        assert!((stamp - r["time"].as_f64().unwrap()).abs() < 1e-9);
    }
    assert!(replayed
        .iter()
        .any(|e| e["rule"] == "speeding_velocity_pushes_up"
            && e["kind"] == "fired"
            && e["severity"] == "ERROR"));
}
