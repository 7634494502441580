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
        "recorder_node" => PathBuf::from(env!("CARGO_BIN_EXE_recorder_node")),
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
    spawn_under(&[], name, args, domain)
}

/// [`spawn`] with a wrapper command in front (`prlimit --fsize=N --`).
fn spawn_under(wrapper: &[&str], name: &str, args: &[&str], domain: u16) -> Proc {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let log = std::env::temp_dir().join(format!(
        "rlshap-suite-{}-{domain}-{k}-{name}.log",
        std::process::id()
    ));
    let file = std::fs::File::create(&log).unwrap();
    let mut cmd = match wrapper.split_first() {
        None => Command::new(bin(name)),
        Some((w, rest)) => {
            let mut c = Command::new(w);
            c.args(rest).arg(bin(name));
            c
        }
    };
    let child = cmd
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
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
        "subscribers:=5",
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
    // A clean run: no ERROR or WARN line from any node, and no colour in a log that is no
    // terminal (the monitor's finding on the route's 120 km/h stretch is logged at INFO).
    for line in log.lines() {
        assert!(
            !line.contains(" WARN ") && !line.contains(" ERROR "),
            "a clean demo run logged: {line}\n{log}"
        );
    }
    assert!(!log.contains('\u{1b}'), "ANSI escape in the log:\n{log}");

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

/// An ONNX actor through the whole suite: the shipped actor exported with `rlshap
/// export-onnx` (dense layers, its background in the metadata) as `model:=X.onnx`. Every step
/// is driven and explained; the bag's explanations are additive to 1e-6 and name the actor.
#[test]
fn demo_with_an_onnx_actor_records_additive_explanations() {
    let dir = tempfile::tempdir().unwrap();
    let onnx = dir.path().join("actor.onnx");
    let out = Command::new(bin("rlshap"))
        .args(["export-onnx"])
        .arg(root().join("models/ddpg_longicontrol.safetensors"))
        .arg(&onnx)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let model_arg = format!("model:={}", onnx.display());
    let (seen, log) = launch_and_record(71, "demo.launch.yaml", dir.path(), &[&model_arg]);
    let n = seen.terminal_step().expect("the route was finished");
    assert!(n > 300, "{n} steps");
    for line in log.lines() {
        assert!(
            !line.contains(" WARN ") && !line.contains(" ERROR "),
            "a clean ONNX demo run logged: {line}\n{log}"
        );
    }
    let id = rlshap_node::model::load(None).unwrap().model_id();
    let mut explained = 0;
    for m in rlshap_bag::Bag::open(&dir.path().join("bag"))
        .unwrap()
        .messages()
        .unwrap()
    {
        if m.topic.ends_with("/explanation") {
            let e = Explanation::decode_cdr(&m.data).unwrap();
            assert!(
                e.additivity_residual.abs() <= 1e-6,
                "step {}: residual {}",
                e.step,
                e.additivity_residual
            );
            let sum: f64 = e.base_value + e.shap_values.iter().sum::<f64>();
            assert!((sum - e.model_output).abs() <= 1e-6);
            assert!((e.model_output - e.policy_action).abs() < 1e-5);
            assert_eq!(e.model_id, id, "the same actor as the safetensors file");
            explained += 1;
        }
    }
    assert_eq!(explained, n, "every non-terminal step explained in the bag");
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

/// An explanation as the explainer publishes it (7 features), for step `step`.
fn explanation(step: u32) -> Explanation {
    let k = f64::from(step);
    Explanation {
        header: rlshap_msgs::Header {
            stamp: rlshap_msgs::Time::from_nanos(u64::from(step) * 100_000_000),
            frame_id: String::new(),
        },
        episode: 0,
        step,
        method: "exact".into(),
        model_id: "ddpg_longicontrol".into(),
        feature_names: rlshap_sim::ACTOR_FEATURES
            .iter()
            .map(|f| f.name().to_string())
            .collect(),
        feature_values: (0..7).map(|i| k * 0.01 + f64::from(i)).collect(),
        feature_values_normalized: (0..7)
            .map(|i| (k * 0.001 + f64::from(i) * 0.1) % 1.0)
            .collect(),
        shap_values: (0..7).map(|i| (k + f64::from(i)).sin() * 0.1).collect(),
        base_value: 0.12,
        model_output: 0.3,
        policy_action: 0.3,
        additivity_residual: 1e-9,
        background_size: 100,
        compute_time_ms: 4.2,
        ..Default::default()
    }
}

/// Where the recorder runs out of room: a small tmpfs (root or CAP_SYS_ADMIN), else a file
/// size limit (`prlimit --fsize`, which the recorder meets as EFBIG). Unmounts on drop.
struct SmallDisk {
    /// The recorder's output directory lives here.
    dir: PathBuf,
    /// Mount point of the tmpfs, if one was mounted.
    mounted: Option<PathBuf>,
    /// `prlimit` arguments to put in front of the recorder.
    wrapper: Vec<String>,
    /// What a write beyond the room fails with.
    error: &'static str,
}

impl SmallDisk {
    fn tmpfs(base: &Path, bytes: u64) -> Option<SmallDisk> {
        let mnt = base.join("disk");
        std::fs::create_dir_all(&mnt).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(&mnt)
            .output()
            .ok()?;
        if !out.status.success() {
            eprintln!(
                "mounting a tmpfs failed ({}): using a file size limit instead",
                String::from_utf8_lossy(&out.stderr).trim()
            );
            return None;
        }
        Some(SmallDisk {
            dir: mnt.clone(),
            mounted: Some(mnt),
            wrapper: Vec::new(),
            error: "No space left on device",
        })
    }

    fn file_size_limit(base: &Path, bytes: u64) -> SmallDisk {
        SmallDisk {
            dir: base.to_path_buf(),
            mounted: None,
            wrapper: vec!["prlimit".into(), format!("--fsize={bytes}"), "--".into()],
            error: "File too large",
        }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        if let Some(m) = &self.mounted {
            let ok = Command::new("umount")
                .arg(m)
                .status()
                .is_ok_and(|s| s.success());
            if !ok {
                let _ = Command::new("umount").arg("-l").arg(m).status();
            }
        }
    }
}

/// The recorder fills `disk` with explanations from a test-side publisher: it must stop with a
/// clear error, not panic, and `rlshap bag recover` must restore every complete chunk.
fn recorder_runs_out_of_room(disk: &SmallDisk, room: u64, domain: u16) {
    let work = tempfile::tempdir().unwrap();
    let bag = disk.dir.join("full");
    let topics = Topics::default();
    let wrapper: Vec<&str> = disk.wrapper.iter().map(String::as_str).collect();
    let chunk = 16 * 1024;
    let mut rec = spawn_under(
        &wrapper,
        "recorder_node",
        &[
            "--output",
            bag.to_str().unwrap(),
            "--topics",
            &topics.explanation,
            "--chunk-size",
            &chunk.to_string(),
        ],
        domain,
    );
    let mut ros = RosNode::on_domain("test_publisher", domain, true).unwrap();
    let publ = ros
        .publisher::<Explanation>(&topics.explanation, &QosArgs::default().profile())
        .unwrap();
    let start = Instant::now();
    while ros.subscribers(&publ) < 1 {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the recorder did not match\n{}",
            rec.output()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));
    // About 2,000 messages per second until the recorder gives up (a few times the room).
    let mut sent = 0u32;
    let status = loop {
        if let Ok(Some(st)) = rec.child.try_wait() {
            break Some(st);
        }
        if start.elapsed() > Duration::from_secs(40) {
            break None;
        }
        for _ in 0..20 {
            publ.publish(explanation(sent)).unwrap();
            sent += 1;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let log = rec.output();
    let status =
        status.unwrap_or_else(|| panic!("the recorder kept running after {sent} messages\n{log}"));
    assert!(!status.success(), "{status:?}\n{log}");
    assert!(!log.contains("panicked"), "{log}");
    assert!(
        log.contains(disk.error) && log.contains("error") && log.contains("rlshap bag recover"),
        "{log}"
    );
    let payload_len = rlshap_msgs::cdr::encode(&explanation(0)).unwrap().len() as u64;

    // What was written is kept: finalized, or recoverable from the complete chunks.
    let file = bag.join("full_0.mcap");
    let len = std::fs::metadata(&file).unwrap().len();
    assert!(
        len <= room && len > room / 2,
        "{len} of {room} bytes\n{log}"
    );
    let recovered = work.path().join("recovered");
    let out = Command::new(bin("rlshap"))
        .args(["bag", "recover"])
        .arg(&file)
        .arg("--out")
        .arg(&recovered)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    let msgs = rlshap_bag::Bag::open(&recovered)
        .unwrap()
        .messages()
        .unwrap();
    // Complete chunks fill the file but for the one cut at the end (and the schema, indexes).
    let min = (room - 2 * chunk - 8 * 1024) / (payload_len + 31 + 16);
    assert!(
        msgs.len() as u64 >= min,
        "recovered {} messages, expected at least {min} ({len} bytes)\n{text}",
        msgs.len()
    );
    // Exactly what was sent, in order; reliable delivery on loopback keeps every step.
    let mut last = None;
    for m in &msgs {
        assert_eq!(m.topic, topics.explanation);
        let e: Explanation = rlshap_msgs::cdr::decode(&m.data).unwrap();
        assert!(
            last.is_none_or(|l| e.step > l),
            "step {} after {last:?}",
            e.step
        );
        assert_eq!(
            m.data,
            rlshap_msgs::cdr::encode(&explanation(e.step)).unwrap()
        );
        last = Some(e.step);
    }
    let check = Command::new(bin("rlshap"))
        .args(["bag", "check"])
        .arg(&recovered)
        .output()
        .unwrap();
    assert!(check.status.success(), "{check:?}");
    eprintln!(
        "recorder stopped after {sent} sent; {} recovered from {len} bytes",
        msgs.len()
    );
}

#[test]
fn recorder_on_a_full_disk_stops_with_a_clear_error_and_keeps_the_complete_chunks() {
    let base = tempfile::tempdir().unwrap();
    let room = 256 * 1024;
    // A real full file system where we may mount one (root on CI), else the file size limit.
    let disk = SmallDisk::tmpfs(base.path(), room)
        .unwrap_or_else(|| SmallDisk::file_size_limit(base.path(), room));
    recorder_runs_out_of_room(&disk, room, 81);
}

#[test]
fn recorder_beyond_its_file_size_limit_stops_with_a_clear_error_and_keeps_the_complete_chunks() {
    let base = tempfile::tempdir().unwrap();
    let room = 256 * 1024;
    recorder_runs_out_of_room(&SmallDisk::file_size_limit(base.path(), room), room, 82);
}

/// Step (and stamp) of a recorded suite message, for failure messages.
fn describe(topic: &str, data: &[u8]) -> String {
    use rlshap_msgs::cdr::decode;
    let t = Topics::default();
    if topic == t.state {
        decode::<VehicleState>(data).map(|m| format!("step {} {:?}", m.step, m.header.stamp))
    } else if topic == t.preview {
        decode::<SpeedLimitPreview>(data).map(|m| format!("step {} {:?}", m.step, m.header.stamp))
    } else if topic == t.command {
        decode::<AccelerationCommand>(data).map(|m| format!("step {} {:?}", m.step, m.header.stamp))
    } else if topic == t.explanation {
        decode::<Explanation>(data).map(|m| format!("step {} {:?}", m.step, m.header.stamp))
    } else {
        decode::<rlshap_msgs::Clock>(data).map(|m| format!("{:?}", m.clock))
    }
    .unwrap_or_else(|e| format!("undecodable: {e}"))
}

/// Payloads per topic, in recorded order.
fn payloads_by_topic(bag: &Path) -> BTreeMap<String, Vec<Vec<u8>>> {
    let mut by_topic: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in rlshap_bag::Bag::open(bag).unwrap().messages().unwrap() {
        by_topic.entry(m.topic).or_default().push(m.data);
    }
    by_topic
}

#[test]
fn two_lockstep_demo_runs_record_identical_payloads_per_topic() {
    let dir = tempfile::tempdir().unwrap();
    let launch_file = root().join("launch_configs/demo.launch.yaml");
    // One run after the other. (Run at once on two domains, 3 of 34 tries failed; in the one
    // whose output was kept, both recorders also got the other run's acceleration commands
    // and each sim_node ignored hundreds: samples crossed ROS_DOMAIN_IDs. Not explained yet.)
    let mut recorded = Vec::new();
    let mut logs = Vec::new();
    for (domain, name) in [(83u16, "a"), (84, "b")] {
        let bag = dir.path().join(name);
        let bag_arg = format!("bag:={}", bag.display());
        let mut p = spawn(
            "rlshap",
            &["launch", launch_file.to_str().unwrap(), &bag_arg],
            domain,
        );
        let status = p.wait(Duration::from_secs(180));
        let log = p.output();
        assert!(
            status.is_some_and(|s| s.success()),
            "launch failed: {status:?}\n{log}"
        );
        // Only this run's policy answered (see above).
        assert!(
            log.contains("commands ignored 0,"),
            "sim_node got commands for other steps\n{log}"
        );
        recorded.push(payloads_by_topic(&bag));
        logs.push(log);
    }
    let t = Topics::default();
    let (a, b) = (&recorded[0], &recorded[1]);
    let states = &a[&t.state];
    let n = states.len();
    assert!(n > 300, "{n} states");
    for topic in [&t.state, &t.preview, &t.command, &t.explanation, &t.clock] {
        let (pa, pb) = (&a[topic.as_str()], &b[topic.as_str()]);
        // The explanation's compute_time_ms is wall time by design: compare the rest.
        let mask = |p: &Vec<Vec<u8>>| -> Vec<Vec<u8>> {
            if topic != &t.explanation {
                return p.clone();
            }
            p.iter()
                .map(|d| {
                    let mut e: Explanation = rlshap_msgs::cdr::decode(d).unwrap();
                    assert_eq!(
                        &rlshap_msgs::cdr::encode(&e).unwrap(),
                        d,
                        "re-encodes as is"
                    );
                    e.compute_time_ms = 0.0;
                    rlshap_msgs::cdr::encode(&e).unwrap()
                })
                .collect()
        };
        let (ma, mb) = (mask(pa), mask(pb));
        if ma != mb {
            let first = ma.iter().zip(&mb).position(|(x, y)| x != y);
            let tail = |l: &str| {
                l.lines()
                    .rev()
                    .take(40)
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .collect::<Vec<_>>()
                    .join("\n")
            };
            panic!(
                "{topic}: {} vs {} messages, first difference at {first:?}: {:?} vs {:?}\nrun a:\n{}\nrun b:\n{}",
                ma.len(),
                mb.len(),
                first.map(|k| describe(topic, &ma[k])),
                first.map(|k| describe(topic, &mb[k])),
                tail(&logs[0]),
                tail(&logs[1])
            );
        }
    }
    // Every step is there once: states and previews of steps 0..=n-1, commands and
    // explanations of all but the terminal state, /clock with every state.
    assert_eq!(a[&t.preview].len(), n);
    assert_eq!(a[&t.command].len(), n - 1);
    assert_eq!(a[&t.explanation].len(), n - 1);
    assert_eq!(a[&t.clock].len(), n);
    let steps: Vec<u32> = states
        .iter()
        .map(|d| rlshap_msgs::cdr::decode::<VehicleState>(d).unwrap().step)
        .collect();
    assert_eq!(steps, (0..n as u32).collect::<Vec<_>>());
}

/// Steps per topic in a bag.
fn steps_by_topic(bag: &Path) -> BTreeMap<String, Vec<u32>> {
    use rlshap_msgs::cdr::decode;
    let t = Topics::default();
    let mut out: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for (topic, payloads) in payloads_by_topic(bag) {
        let steps: Vec<u32> = payloads
            .iter()
            .filter_map(|d| {
                if topic == t.state {
                    decode::<VehicleState>(d).ok().map(|m| m.step)
                } else if topic == t.preview {
                    decode::<SpeedLimitPreview>(d).ok().map(|m| m.step)
                } else if topic == t.command {
                    decode::<AccelerationCommand>(d).ok().map(|m| m.step)
                } else if topic == t.explanation {
                    decode::<Explanation>(d).ok().map(|m| m.step)
                } else {
                    None
                }
            })
            .collect();
        if !steps.is_empty() {
            out.insert(topic, steps);
        }
    }
    out
}

/// The four demo nodes started by hand (as `launch_configs/demo.launch.yaml` starts them).
fn demo_nodes(bag: &Path, domain: u16) -> Vec<(&'static str, Proc)> {
    let bag = bag.to_str().unwrap();
    vec![
        (
            "recorder_node",
            spawn("recorder_node", &["--output", bag], domain),
        ),
        ("policy_node", spawn("policy_node", &[], domain)),
        (
            "explainer_node",
            spawn("explainer_node", &["--method", "exact"], domain),
        ),
        (
            "sim_node",
            spawn(
                "sim_node",
                &[
                    "--preset",
                    "paper",
                    "--wait-subscribers",
                    "3",
                    "--explanation-lag",
                    "8",
                ],
                domain,
            ),
        ),
    ]
}

/// `kill -INT` to all of them in one call, then every one must exit 0.
fn interrupt_all(nodes: &mut [(&'static str, Proc)]) {
    let pids: Vec<String> = nodes
        .iter_mut()
        .filter_map(|(_, p)| {
            matches!(p.child.try_wait(), Ok(None)).then(|| p.child.id().to_string())
        })
        .collect();
    let st = Command::new("kill")
        .arg("-INT")
        .args(&pids)
        .status()
        .unwrap();
    assert!(st.success(), "kill -INT {pids:?}");
    for (name, p) in nodes.iter_mut() {
        let status = p.wait(Duration::from_secs(60));
        assert!(
            status.is_some_and(|s| s.success()),
            "{name} did not stop cleanly on SIGINT: {status:?}\n{}",
            p.output()
        );
    }
}

#[test]
fn kill_int_of_every_node_at_once_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let t = Topics::default();

    // 1. As `ros2 launch` stops the demo: sim_node ends the episode and exits, then every other
    //    node gets SIGINT at the same moment. The bag holds the whole episode.
    let bag = dir.path().join("after_episode");
    let mut nodes = demo_nodes(&bag, 89);
    let st = nodes[3].1.wait(Duration::from_secs(180));
    assert!(
        st.is_some_and(|s| s.success()),
        "sim_node: {st:?}\n{}",
        nodes[3].1.output()
    );
    interrupt_all(&mut nodes);
    let steps = steps_by_topic(&bag);
    let n = |topic: &str| steps.get(topic).map_or(0, Vec::len);
    assert_eq!(
        (n(&t.state), n(&t.preview), n(&t.command), n(&t.explanation)),
        (750, 750, 749, 749),
        "states, previews, commands, explanations"
    );
    assert_eq!(steps[&t.explanation], (0..749).collect::<Vec<u32>>());

    // 2. Mid-episode: all four get SIGINT at once while the explainer has a backlog. Every
    //    step the simulator published is in the bag, and every command recorded is explained.
    let bag = dir.path().join("mid_episode");
    let mut nodes = demo_nodes(&bag, 90);
    let start = Instant::now();
    while !nodes[3].1.output().contains("driving 1 episode") {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{}",
            nodes[3].1.output()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Long enough for some steps, short enough that the episode (exact SHAP, explanation lag
    // 8: at least ~2 s for 749 steps on two fast cores) is not over.
    std::thread::sleep(Duration::from_millis(800));
    interrupt_all(&mut nodes);
    let steps = steps_by_topic(&bag);
    let states = &steps[&t.state];
    let s = states.len() as u32;
    assert!((1..749).contains(&s), "stopped mid-episode: {s} states");
    assert_eq!(
        states,
        &(0..s).collect::<Vec<u32>>(),
        "states in order, none missing"
    );
    assert_eq!(steps[&t.preview], *states, "a preview for every state");
    let commands = &steps[&t.command];
    assert!(
        commands.len() as u32 == s || commands.len() as u32 + 1 == s,
        "{} commands for {s} states",
        commands.len()
    );
    assert_eq!(commands, &(0..commands.len() as u32).collect::<Vec<u32>>());
    assert_eq!(
        steps.get(&t.explanation),
        Some(commands),
        "every recorded command explained"
    );
}

/// A subscriber that does not get every step says so: explainer_node, fed steps 0, 1, 2, 5
/// and 6, reports the two steps that never arrived in /diagnostics (WARN) and in its log.
#[test]
fn explainer_reports_steps_that_never_arrived_in_diagnostics() {
    let domain = 86;
    let mut ex = spawn("explainer_node", &["--method", "deep"], domain);
    let mut ros = RosNode::on_domain("test_feeder", domain, true).unwrap();
    let t = Topics::default();
    let q = QosArgs::default().profile();
    let ps = ros.publisher::<VehicleState>(&t.state, &q).unwrap();
    let pp = ros.publisher::<SpeedLimitPreview>(&t.preview, &q).unwrap();
    let pc = ros
        .publisher::<AccelerationCommand>(&t.command, &q)
        .unwrap();
    let mut diag = ros
        .subscription::<rlshap_msgs::DiagnosticArray>(
            &t.diagnostics,
            &rlshap_node::qos::diagnostics_profile(),
        )
        .unwrap();
    let start = Instant::now();
    while !(ros.subscribers(&ps) >= 1 && ros.subscribers(&pc) >= 1 && ros.publishers(&diag) >= 1) {
        assert!(start.elapsed() < Duration::from_secs(20), "{}", ex.output());
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));
    for step in [0u32, 1, 2, 5, 6] {
        let header = rlshap_msgs::Header {
            stamp: rlshap_msgs::Time::from_nanos(u64::from(step) * 100_000_000),
            frame_id: "route".into(),
        };
        let limit = 50.0 / 3.6;
        pp.publish(SpeedLimitPreview {
            header: header.clone(),
            step,
            current_limit: limit,
            future_limit_1: limit,
            future_limit_2: limit,
            future_distance_1: 150.0,
            future_distance_2: 150.0,
            horizon: 150.0,
            ..Default::default()
        })
        .unwrap();
        ps.publish(VehicleState {
            header: header.clone(),
            step,
            velocity: f64::from(step),
            energy_factor: 1.0,
            ..Default::default()
        })
        .unwrap();
        pc.publish(AccelerationCommand {
            header,
            step,
            action: 0.5,
            model_id: "test".into(),
            ..Default::default()
        })
        .unwrap();
    }
    let mut reported = None;
    let start = Instant::now();
    while reported.is_none() && start.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(50));
        for (d, _) in diag.drain() {
            for s in d.status.iter().filter(|s| s.name == "explainer_node") {
                let v = |k: &str| {
                    s.values
                        .iter()
                        .find(|kv| kv.key == k)
                        .map(|kv| kv.value.clone())
                };
                if v("explained").as_deref() == Some("5") {
                    reported = Some((
                        s.level,
                        s.message.clone(),
                        v("missed_states"),
                        v("missed_commands"),
                    ));
                }
            }
        }
    }
    ex.kill();
    let log = ex.output();
    let (level, message, states, commands) =
        reported.unwrap_or_else(|| panic!("no diagnostics after 5 explanations\n{log}"));
    assert_eq!(level, rlshap_msgs::DiagnosticStatus::WARN, "{message}");
    assert!(message.contains("never arrived"), "{message}");
    assert_eq!(
        (states.as_deref(), commands.as_deref()),
        (Some("2"), Some("2"))
    );
    assert!(
        log.contains("2 state(s) before episode 0 step 5 never arrived"),
        "{log}"
    );
}
