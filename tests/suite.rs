//! End-to-end tests of the node suite over real DDS (RustDDS) on loopback: the launcher and the
//! node executables as separate processes, a private ROS_DOMAIN_ID per test, bounded timeouts.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use rlshap_msgs::{AccelerationCommand, Explanation, SpeedLimitPreview, VehicleState};
use rlshap_node::qos::QosArgs;
use rlshap_node::{RosNode, Topics, WaitSet};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bin(name: &str) -> PathBuf {
    match name {
        "rlshap" => PathBuf::from(env!("CARGO_BIN_EXE_rlshap")),
        "sim_node" => PathBuf::from(env!("CARGO_BIN_EXE_sim_node")),
        "policy_node" => PathBuf::from(env!("CARGO_BIN_EXE_policy_node")),
        "explainer_node" => PathBuf::from(env!("CARGO_BIN_EXE_explainer_node")),
        other => panic!("unknown binary {other}"),
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A node process whose output goes to a file (a pipe nobody reads would block it).
struct Proc {
    child: Child,
    log: PathBuf,
}

fn spawn(name: &str, args: &[&str], domain: u16) -> Proc {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let log = std::env::temp_dir().join(format!(
        "rlshap-suite-{}-{domain}-{k}-{name}.log",
        std::process::id()
    ));
    let file = std::fs::File::create(&log).unwrap();
    let child = Command::new(bin(name))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RLSHAP_LOOPBACK", "1")
        .env("ROS_DISTRO", "jazzy")
        .env("RUST_LOG", "info,rustdds=error,ros2_client=error")
        .stdin(Stdio::null())
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .spawn()
        .unwrap();
    Proc { child, log }
}

impl Proc {
    fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Ok(Some(st)) = self.child.try_wait() {
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        None
    }

    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Everything it printed so far.
    fn output(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.log);
    }
}

/// Everything the suite published, by step.
#[derive(Default)]
struct Seen {
    states: BTreeMap<u32, Vec<VehicleState>>,
    previews: BTreeMap<u32, Vec<SpeedLimitPreview>>,
    commands: BTreeMap<u32, Vec<AccelerationCommand>>,
    explanations: BTreeMap<u32, Vec<Explanation>>,
}

impl Seen {
    fn terminal_step(&self) -> Option<u32> {
        self.states
            .values()
            .flatten()
            .find(|s| s.terminated || s.truncated)
            .map(|s| s.step)
    }
}

/// A test-side node that records the suite's topics until `done` holds or the time is up.
struct Recorder {
    ros: RosNode,
    states: rlshap_node::Sub<VehicleState>,
    previews: rlshap_node::Sub<SpeedLimitPreview>,
    commands: rlshap_node::Sub<AccelerationCommand>,
    explanations: rlshap_node::Sub<Explanation>,
    ws: WaitSet,
}

impl Recorder {
    fn new(domain: u16) -> Recorder {
        let mut ros = RosNode::on_domain("test_recorder", domain, true).unwrap();
        let t = Topics::default();
        let qos = QosArgs {
            qos_depth: 1000,
            ..QosArgs::default()
        }
        .profile();
        let mut states = ros.subscription(&t.state, &qos).unwrap();
        let mut previews = ros.subscription(&t.preview, &qos).unwrap();
        let mut commands = ros.subscription(&t.command, &qos).unwrap();
        let mut explanations = ros.subscription(&t.explanation, &qos).unwrap();
        let mut ws = WaitSet::new().unwrap();
        ws.add(&mut states, 0).unwrap();
        ws.add(&mut previews, 1).unwrap();
        ws.add(&mut commands, 2).unwrap();
        ws.add(&mut explanations, 3).unwrap();
        Recorder {
            ros,
            states,
            previews,
            commands,
            explanations,
            ws,
        }
    }

    fn record(&mut self, timeout: Duration, mut done: impl FnMut(&Seen) -> bool) -> Seen {
        let mut seen = Seen::default();
        let start = Instant::now();
        while start.elapsed() < timeout && !done(&seen) {
            self.ws.wait(Duration::from_millis(50));
            for (m, _) in self.states.drain() {
                seen.states.entry(m.step).or_default().push(m);
            }
            for (m, _) in self.previews.drain() {
                seen.previews.entry(m.step).or_default().push(m);
            }
            for (m, _) in self.commands.drain() {
                seen.commands.entry(m.step).or_default().push(m);
            }
            for (m, _) in self.explanations.drain() {
                seen.explanations.entry(m.step).or_default().push(m);
            }
        }
        let _ = &self.ros;
        seen
    }
}

/// Runs `launch_configs/<file>` in lockstep on `domain` (bag in `dir`, `args` as `name:=value`)
/// with a test recorder as the fourth state subscriber; returns what was published once every
/// non-terminal step is explained, and the launcher's output. The launch must exit cleanly.
fn launch_and_record(domain: u16, file: &str, dir: &Path, args: &[&str]) -> (Seen, String) {
    let mut rec = Recorder::new(domain);
    let launch_file = root().join("launch_configs").join(file);
    let bag_arg = format!("bag:={}", dir.join("bag").display());
    let mut all = vec![
        "launch",
        launch_file.to_str().unwrap(),
        &bag_arg,
        "subscribers:=4",
    ];
    all.extend_from_slice(args);
    let mut launch = spawn("rlshap", &all, domain);
    let seen = rec.record(Duration::from_secs(120), |s| {
        s.terminal_step()
            .is_some_and(|n| s.explanations.len() as u32 >= n)
    });
    let status = launch.wait(Duration::from_secs(60));
    let log = launch.output();
    assert!(
        status.is_some_and(|s| s.success()),
        "launch failed: {status:?}\n{log}"
    );
    (seen, log)
}

#[test]
fn demo_lockstep_every_step_has_state_preview_command_and_explanation() {
    let dir = tempfile::tempdir().unwrap();
    let (seen, log) = launch_and_record(61, "demo.launch.yaml", dir.path(), &[]);

    let n = seen.terminal_step().expect("the route was finished");
    assert!(n > 300, "{n} steps");
    for step in 0..=n {
        assert_eq!(
            seen.states.get(&step).map_or(0, Vec::len),
            1,
            "states of step {step}"
        );
        assert_eq!(
            seen.previews.get(&step).map_or(0, Vec::len),
            1,
            "previews of step {step}"
        );
    }
    for step in 0..n {
        let c = &seen.commands[&step];
        assert_eq!(c.len(), 1, "commands of step {step}");
        assert!(c[0].action.is_finite() && !c[0].fallback);
        let e = &seen
            .explanations
            .get(&step)
            .unwrap_or_else(|| panic!("no explanation for step {step}\n{log}"));
        assert_eq!(e.len(), 1, "explanations of step {step}");
        let e = &e[0];
        assert_eq!(e.method, "exact");
        assert_eq!(e.shap_values.len(), e.feature_names.len());
        assert!(
            e.additivity_residual.abs() <= 1e-6,
            "step {step}: residual {}",
            e.additivity_residual
        );
        let sum: f64 = e.base_value + e.shap_values.iter().sum::<f64>();
        assert!((sum - e.model_output).abs() <= 1e-6);
        // The explained output is the action the policy sent (same actor, same state).
        assert!(
            (e.model_output - e.policy_action).abs() < 1e-5,
            "step {step}: {} vs {}",
            e.model_output,
            e.policy_action
        );
        assert_eq!(e.header.stamp, seen.states[&step][0].header.stamp);
    }
    assert!(
        !seen.commands.contains_key(&n),
        "the terminal state gets no command"
    );

    // The live explanations equal an offline explanation of the same states.
    let model = rlshap_node::model::load(None).unwrap();
    let bgset = rlshap_node::explain::background(&model, None).unwrap();
    let ex = rlshap_node::explain::build(
        rlshap_node::explain::Method::Exact,
        &model,
        &bgset,
        rlshap_node::explain::Precision::F32,
        0,
        false,
    )
    .unwrap();
    for step in [0, n / 3, n / 2, n - 1] {
        let e = &seen.explanations[&step][0];
        let offline = ex.explain(&e.feature_values_normalized).unwrap();
        for (a, b) in offline.phi.iter().zip(&e.shap_values) {
            assert!((a - b).abs() < 1e-6, "step {step}: offline {a} vs live {b}");
        }
    }
}

/// The paper's own agent live (launch_configs/paper.launch.yaml): the 8-input actor drives
/// the paper route over DDS and the explainer node's DeepSHAP answer for the paper's state
/// gives the paper's Figure 4. The suite publishes the state before each action, so the
/// notebook's log index 270 (the state after step 271) is the suite's step 271.
#[test]
fn paper_agent_live_gives_the_papers_figure_4() {
    let dir = tempfile::tempdir().unwrap();
    let model_arg = format!(
        "model:={}",
        root().join("models/paper_ddpg_actor.safetensors").display()
    );
    let bg_arg = format!(
        "background:={}",
        root().join("models/paper_route_states.csv").display()
    );
    let (seen, _) = launch_and_record(79, "paper.launch.yaml", dir.path(), &[&model_arg, &bg_arg]);
    let n = seen.terminal_step().expect("the route was finished");
    assert!((800..900).contains(&n), "{n} steps");
    assert!(seen
        .commands
        .values()
        .flatten()
        .all(|c| c.action.is_finite() && !c.fallback));
    let e = &seen.explanations[&271][0];
    assert_eq!(e.method, "deep");
    assert_eq!(e.feature_names.len(), 8);
    assert_eq!(e.feature_names[7], "energy_factor");
    assert!(
        (e.base_value - 0.08).abs() <= 0.005,
        "base {}",
        e.base_value
    );
    for (name, want) in [
        ("velocity", -0.78),
        ("prev_acceleration", 0.09),
        ("current_speed_limit", 1.45),
    ] {
        let i = e.feature_names.iter().position(|f| f == name).unwrap();
        let got = e.shap_values[i];
        assert!(
            (got - want).abs() <= 0.005,
            "{name}: {got} vs the paper's {want}"
        );
    }
    let sum: f64 = e.base_value + e.shap_values.iter().sum::<f64>();
    assert!((sum - e.model_output).abs() <= 1e-6);
    assert!((e.model_output - e.policy_action).abs() < 1e-5);
}

#[test]
fn policy_restart_mid_episode_resumes_lockstep() {
    let domain = 62;
    let mut rec = Recorder::new(domain);
    let mut sim = spawn(
        "sim_node",
        &[
            "--preset",
            "paper",
            "--wait-subscribers",
            "2",
            "--resend-ms",
            "300",
        ],
        domain,
    );
    let mut policy = spawn("policy_node", &[], domain);
    // Let it drive a little, then kill the policy and start a new one.
    let first = rec.record(Duration::from_secs(60), |s| s.commands.len() > 100);
    assert!(
        first.commands.len() > 100,
        "states {} commands {}\nsim: {}\npolicy: {}",
        first.states.len(),
        first.commands.len(),
        sim.output(),
        policy.output()
    );
    policy.kill();
    std::thread::sleep(Duration::from_millis(800));
    let mut policy2 = spawn("policy_node", &[], domain);
    let rest = rec.record(Duration::from_secs(60), |s| s.terminal_step().is_some());
    let st = sim.wait(Duration::from_secs(30));
    policy2.kill();
    let sim_log = sim.output();
    assert!(
        st.is_some_and(|s| s.success()),
        "sim_node: {st:?}\n{sim_log}"
    );
    assert!(
        rest.terminal_step().is_some(),
        "the episode finished after the restart"
    );
    assert!(sim_log.contains("states re-sent"), "{sim_log}");
}

#[test]
fn missing_or_corrupt_actor_file_exits_non_zero_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.safetensors");
    std::fs::write(&corrupt, b"\x10\x00\x00\x00\x00\x00\x00\x00{not json}").unwrap();
    // A valid file asking for a feature the simulator does not provide.
    let mut odd =
        rlshap_nn::ActorModel::load(&root().join("models/paper_ddpg_actor.safetensors")).unwrap();
    odd.feature_names[7] = "tyre_pressure".into();
    let unknown = dir.path().join("unknown_feature.safetensors");
    odd.save(&unknown).unwrap();
    for (path, needle) in [
        (
            dir.path().join("missing.safetensors"),
            "missing.safetensors",
        ),
        (corrupt.clone(), "corrupt.safetensors"),
        (unknown.clone(), "tyre_pressure"),
    ] {
        for node in ["policy_node", "explainer_node"] {
            let mut p = spawn(node, &["--model", path.to_str().unwrap()], 63);
            let st = p.wait(Duration::from_secs(20)).expect("exits");
            let err = p.output();
            assert!(!st.success(), "{node} accepted {}", path.display());
            assert!(
                err.contains(needle) && err.contains("error"),
                "{node}: {err}"
            );
            assert!(!err.contains("panicked"), "{node}: {err}");
        }
    }
    // Unknown flags are rejected too.
    let st = spawn("sim_node", &["--frobnicate"], 63)
        .wait(Duration::from_secs(20))
        .expect("exits");
    assert_eq!(st.code(), Some(2));
}
