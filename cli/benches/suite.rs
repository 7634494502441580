//! Benchmarks of the whole suite over DDS on loopback (run: `cargo bench -p rlshap --bench suite`):
//!
//! 1. lockstep demo route (paper preset, shipped actor, exact SHAP): wall time of
//!    `rlshap launch launch_configs/demo.launch.yaml`;
//! 2. realtime at 10 Hz: state → explanation latency (p50, p99) measured by a subscriber on
//!    the same host, and the resident memory of each node.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use rlshap_msgs::{Explanation, VehicleState};
use rlshap_node::qos::QosArgs;
use rlshap_node::{RosNode, Topics, WaitSet};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn spawn(bin: &str, args: &[&str], domain: u16) -> Child {
    Command::new(bin)
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DISTRO", "jazzy")
        .env("RUST_LOG", "error")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();

    if std::env::var("RLSHAP_BENCH_SKIP_LOCKSTEP").is_ok() {
        return realtime();
    }
    // 1. Lockstep demo route.
    let bag = format!("bag:={}", dir.path().join("demo").display());
    let t = Instant::now();
    let st = spawn(
        env!("CARGO_BIN_EXE_rlshap"),
        &[
            "launch",
            root.join("launch_configs/demo.launch.yaml")
                .to_str()
                .unwrap(),
            &bag,
        ],
        91,
    )
    .wait()
    .unwrap();
    assert!(st.success());
    println!(
        "lockstep demo (paper route, exact SHAP, K=100, launch to exit): {:.2} s wall",
        t.elapsed().as_secs_f64()
    );

    realtime();
}

/// Realtime latency and memory.
fn realtime() {
    let domain = 92;
    let mut ros = RosNode::on_domain("bench_listener", domain, true).unwrap();
    let topics = Topics::default();
    let qos = QosArgs {
        qos_depth: 100,
        ..QosArgs::default()
    }
    .profile();
    let mut states = ros
        .subscription::<VehicleState>(&topics.state, &qos)
        .unwrap();
    let mut expl = ros
        .subscription::<Explanation>(&topics.explanation, &qos)
        .unwrap();
    let mut ws = WaitSet::new().unwrap();
    ws.add(&mut states, 0).unwrap();
    ws.add(&mut expl, 1).unwrap();
    let mut nodes = vec![
        (
            "policy_node",
            spawn(env!("CARGO_BIN_EXE_policy_node"), &[], domain),
        ),
        (
            "explainer_node",
            spawn(
                env!("CARGO_BIN_EXE_explainer_node"),
                &["--method", "exact"],
                domain,
            ),
        ),
        (
            "sim_node",
            spawn(
                env!("CARGO_BIN_EXE_sim_node"),
                &[
                    "--preset",
                    "paper",
                    "--mode",
                    "realtime",
                    "--wait-subscribers",
                    "2",
                ],
                domain,
            ),
        ),
    ];
    let mut t_state: BTreeMap<u32, Instant> = BTreeMap::new();
    let mut lat: Vec<f64> = Vec::new();
    let mut rss: BTreeMap<&str, u64> = BTreeMap::new();
    let start = Instant::now();
    let run_for = Duration::from_secs(
        std::env::var("RLSHAP_BENCH_SECS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(30),
    );
    while start.elapsed() < run_for + Duration::from_secs(10)
        && lat.len() < (run_for.as_secs() * 10) as usize
    {
        ws.wait(Duration::from_millis(5));
        let now = Instant::now();
        for (s, _) in states.drain() {
            t_state.entry(s.step).or_insert(now);
        }
        for (e, _) in expl.drain() {
            if let Some(t0) = t_state.get(&e.step) {
                lat.push((now - *t0).as_secs_f64() * 1e3);
            }
        }
        for (name, c) in &nodes {
            if let Some(kb) = rss_kb(c.id()) {
                let e = rss.entry(name).or_insert(0);
                *e = (*e).max(kb);
            }
        }
    }
    for (_, c) in nodes.iter_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    lat.sort_by(|a, b| a.total_cmp(b));
    assert!(!lat.is_empty(), "no explanations received");
    println!(
        "realtime 10 Hz, exact SHAP: {} steps, state→explanation latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        lat.len(),
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat[lat.len() - 1]
    );
    for (name, kb) in rss {
        println!("resident memory {name}: {:.1} MiB", kb as f64 / 1024.0);
    }
}
