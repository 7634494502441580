//! Benchmarks of the whole suite over DDS on loopback (run: `cargo bench -p rlshap --bench suite`):
//!
//! 1. lockstep demo route (paper preset, shipped actor, exact SHAP): wall time of
//!    `rlshap launch launch_configs/demo.launch.yaml`;
//! 2. realtime at 10 Hz: state → explanation latency (p50, p99) measured by a subscriber on
//!    the same host, and the resident memory of each node.
//!
//! With `RLSHAP_BENCH_SECURE=1` (and `--features security`) both run twice in the same process,
//! plain and with DDS Security (a keystore from launch_configs/security_policy.xml, Enforce, the
//! secure demo launch file), and the secure/plain ratios are printed.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use rlshap_msgs::{Explanation, VehicleState};
use rlshap_node::qos::QosArgs;
use rlshap_node::{RosNode, Topics, WaitSet};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The security variables of a secured run (keystore), or none.
fn security_env(keystore: Option<&Path>) -> Vec<(&'static str, String)> {
    match keystore {
        None => vec![],
        Some(k) => vec![
            ("ROS_SECURITY_ENABLE", "true".into()),
            ("ROS_SECURITY_STRATEGY", "Enforce".into()),
            ("ROS_SECURITY_KEYSTORE", k.display().to_string()),
        ],
    }
}

fn spawn(bin: &str, args: &[&str], domain: u16) -> Child {
    spawn_env(bin, args, domain, &[])
}

fn spawn_env(bin: &str, args: &[&str], domain: u16, env: &[(&str, String)]) -> Child {
    Command::new(bin)
        .args(args)
        .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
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
    let keystore = std::env::var("RLSHAP_BENCH_SECURE").is_ok().then(|| {
        let ks = dir.path().join("ks");
        for (domain, what) in [(91, "lockstep"), (92, "realtime")] {
            let k = ks.join(what);
            let ok = Command::new(env!("CARGO_BIN_EXE_rlshap"))
                .args(["security", "create-keystore"])
                .arg(&k)
                .arg("--policy")
                .arg(root.join("launch_configs/security_policy.xml"))
                .args(["--domain-id", &domain.to_string()])
                .stdout(Stdio::null())
                .status()
                .unwrap()
                .success();
            assert!(
                ok,
                "rlshap security create-keystore (built with --features security?)"
            );
            // The bench's own listener: sros2's allow-all enclave.
            let ok = Command::new(env!("CARGO_BIN_EXE_rlshap"))
                .args(["security", "create-enclave"])
                .arg(&k)
                .args(["/bench_listener", "--domain-id", &domain.to_string()])
                .stdout(Stdio::null())
                .status()
                .unwrap()
                .success();
            assert!(ok);
        }
        ks
    });
    let runs: Vec<Option<PathBuf>> = match &keystore {
        None => vec![None],
        Some(k) => vec![None, Some(k.clone())],
    };
    let mut lockstep = Vec::new();
    let mut latency = Vec::new();
    for ks in &runs {
        let label = if ks.is_some() { "secure" } else { "plain" };
        if std::env::var("RLSHAP_BENCH_SKIP_LOCKSTEP").is_err() {
            // 1. Lockstep demo route.
            let bag = format!(
                "bag:={}",
                dir.path().join(format!("demo_{label}")).display()
            );
            let (launch, extra) = match ks {
                None => ("launch_configs/demo.launch.yaml", String::new()),
                Some(k) => (
                    "launch_configs/secure_demo.launch.yaml",
                    format!("keystore:={}", k.join("lockstep").display()),
                ),
            };
            let launch = root.join(launch);
            let mut args = vec!["launch", launch.to_str().unwrap(), &bag];
            if !extra.is_empty() {
                args.push(&extra);
            }
            let t = Instant::now();
            let st = spawn(env!("CARGO_BIN_EXE_rlshap"), &args, 91)
                .wait()
                .unwrap();
            assert!(st.success());
            let s = t.elapsed().as_secs_f64();
            println!(
                "lockstep demo ({label}; paper route, exact SHAP, K=100, launch to exit): {s:.2} s wall"
            );
            lockstep.push(s);
        }
        latency.push(realtime(ks.as_ref().map(|k| k.join("realtime")).as_deref()));
    }
    if lockstep.len() == 2 {
        println!(
            "lockstep wall time secure/plain: {:.2}",
            lockstep[1] / lockstep[0]
        );
    }
    if latency.len() == 2 {
        println!(
            "realtime latency secure/plain: p50 {:.2}, p99 {:.2}",
            latency[1].0 / latency[0].0,
            latency[1].1 / latency[0].1
        );
    }
}

/// Realtime latency and memory (with DDS Security from `keystore`); returns (p50, p99) in ms.
fn realtime(keystore: Option<&Path>) -> (f64, f64) {
    let domain = 92;
    let env = security_env(keystore);
    let mut ros = if keystore.is_some() {
        // In-process: the same variables the nodes get.
        for (k, v) in &env {
            std::env::set_var(k, v);
        }
        let r = RosNode::build("bench_listener", domain, true, Some("/bench_listener")).unwrap();
        for (k, _) in &env {
            std::env::remove_var(k);
        }
        r
    } else {
        RosNode::on_domain("bench_listener", domain, true).unwrap()
    };
    let label = if keystore.is_some() {
        "secure"
    } else {
        "plain"
    };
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
            spawn_env(
                env!("CARGO_BIN_EXE_policy_node"),
                &["--enclave", "/longicontrol/policy_node"],
                domain,
                &env,
            ),
        ),
        (
            "explainer_node",
            spawn_env(
                env!("CARGO_BIN_EXE_explainer_node"),
                &[
                    "--method",
                    "exact",
                    "--enclave",
                    "/longicontrol/explainer_node",
                ],
                domain,
                &env,
            ),
        ),
        (
            "sim_node",
            spawn_env(
                env!("CARGO_BIN_EXE_sim_node"),
                &[
                    "--preset",
                    "paper",
                    "--mode",
                    "realtime",
                    "--wait-subscribers",
                    "2",
                    "--enclave",
                    "/longicontrol/sim_node",
                ],
                domain,
                &env,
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
        "realtime 10 Hz, exact SHAP ({label}): {} steps, state→explanation latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        lat.len(),
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat[lat.len() - 1]
    );
    for (name, kb) in rss {
        println!(
            "resident memory {name} ({label}): {:.1} MiB",
            kb as f64 / 1024.0
        );
    }
    (percentile(&lat, 0.5), percentile(&lat, 0.99))
}
