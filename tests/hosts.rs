//! The suite across machines: nodes in Linux network namespaces that the test creates (one per
//! "host", joined by veth pairs on a bridge, addresses from the benchmarking range
//! 198.18.0.0/15, multicast on unless a test turns it off), with faults injected by nftables in
//! the hosts (packet loss by `numgen random`, one-direction partitions). Skips, with a message,
//! only where network namespaces cannot be created (not root, no CAP_SYS_ADMIN).
//!
//! The full bar (the 749-step paper route with exact SHAP at 40 % loss in both directions)
//! is `RLSHAP_HOSTS_FULL=1 cargo test --release -p rlshap --test hosts -- --nocapture`; the
//! default runs use DeepSHAP so that CI stays short. Every test prints a one-line report per
//! fault: steps explained, explanation latency p50/p99, commands timed out, samples lost.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use rlshap_msgs::{
    AccelerationCommand, DiagnosticArray, Explanation, SpeedLimitPreview, VehicleState,
};
use rlshap_node::Topics;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The tests share the two cores: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn bin(name: &str) -> PathBuf {
    match name {
        "sim_node" => PathBuf::from(env!("CARGO_BIN_EXE_sim_node")),
        "policy_node" => PathBuf::from(env!("CARGO_BIN_EXE_policy_node")),
        "explainer_node" => PathBuf::from(env!("CARGO_BIN_EXE_explainer_node")),
        "recorder_node" => PathBuf::from(env!("CARGO_BIN_EXE_recorder_node")),
        other => panic!("unknown binary {other}"),
    }
}

fn run(cmd: &[&str]) -> Result<(), String> {
    let out = Command::new(cmd[0])
        .args(&cmd[1..])
        .output()
        .map_err(|e| format!("{}: {e}", cmd.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{}: {}",
            cmd.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Hosts `a`, `b`, … as network namespaces on one bridge (in a namespace of its own), host `i`
/// at 198.18.<net>.<i+1>/24. Everything is deleted on drop.
struct Hosts {
    prefix: String,
    names: Vec<String>,
    net: u8,
}

impl Hosts {
    /// `None` (and a message) where namespaces cannot be made; any later failure panics.
    fn new(tag: &str, count: usize, multicast: bool) -> Option<Hosts> {
        let prefix = format!("rlh{}{tag}", std::process::id() % 100_000);
        let bridge_ns = format!("{prefix}br");
        if let Err(e) = run(&["ip", "netns", "add", &bridge_ns]) {
            eprintln!("SKIPPED: cannot create network namespaces ({e}); run as root");
            return None;
        }
        let net = (std::process::id() % 200) as u8 + tag.len() as u8;
        let mut hosts = Hosts {
            prefix: prefix.clone(),
            names: Vec::new(),
            net,
        };
        let mc = if multicast { "on" } else { "off" };
        let sh = |cmd: &str| {
            let parts: Vec<&str> = cmd.split_whitespace().collect();
            run(&parts).unwrap_or_else(|e| panic!("{e}"));
        };
        sh(&format!(
            "ip -n {bridge_ns} link add rlhbr type bridge mcast_snooping 0"
        ));
        sh(&format!("ip -n {bridge_ns} link set rlhbr up"));
        for i in 0..count {
            let ns = format!("{prefix}{}", (b'a' + i as u8) as char);
            run(&["ip", "netns", "add", &ns]).unwrap_or_else(|e| panic!("{e}"));
            hosts.names.push(ns.clone());
            let (v, p) = (format!("rlh{i}h"), format!("rlh{i}p"));
            sh(&format!(
                "ip link add {v} netns {ns} type veth peer name {p} netns {bridge_ns}"
            ));
            sh(&format!("ip -n {bridge_ns} link set {p} master rlhbr up"));
            sh(&format!("ip -n {ns} link set lo up"));
            sh(&format!(
                "ip -n {ns} addr add 198.18.{net}.{}/24 dev {v}",
                i + 1
            ));
            sh(&format!("ip -n {ns} link set {v} multicast {mc} up"));
            if multicast {
                sh(&format!("ip -n {ns} route add 224.0.0.0/4 dev {v}"));
            }
            sh(&format!("ip netns exec {ns} nft add table inet rlh_faults"));
            sh(&format!(
                "ip netns exec {ns} nft add chain inet rlh_faults out {{ type filter hook output priority 0 ; }}"
            ));
        }
        Some(hosts)
    }

    fn ns(&self, i: usize) -> &str {
        &self.names[i]
    }

    fn addr(&self, i: usize) -> String {
        format!("198.18.{}.{}", self.net, i + 1)
    }

    /// Drops `percent` % of the packets host `i` sends on the wire (none: 0).
    fn loss(&self, i: usize, percent: u32) {
        self.clear(i);
        if percent > 0 {
            let rule = format!("oifname rlh{i}h numgen random mod 100 < {percent} drop");
            self.nft(i, &format!("add rule inet rlh_faults out {rule}"));
        }
    }

    /// Drops everything host `i` sends on the wire (one direction of a partition).
    fn partition(&self, i: usize) {
        self.clear(i);
        self.nft(
            i,
            &format!("add rule inet rlh_faults out oifname rlh{i}h drop"),
        );
    }

    fn clear(&self, i: usize) {
        self.nft(i, "flush chain inet rlh_faults out");
    }

    fn nft(&self, i: usize, rule: &str) {
        let mut cmd = vec!["ip", "netns", "exec", self.ns(i), "nft"];
        cmd.extend(rule.split_whitespace());
        run(&cmd).unwrap_or_else(|e| panic!("{e}"));
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in &self.names {
            let _ = run(&["ip", "netns", "del", ns]);
        }
        let _ = run(&["ip", "netns", "del", &format!("{}br", self.prefix)]);
    }
}

/// A node process in a host, output to a file.
struct Proc {
    child: Child,
    log: PathBuf,
}

impl Proc {
    fn start(ns: &str, name: &str, args: &[&str], env: &[(&str, String)], dir: &Path) -> Proc {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let log = dir.join(format!("{k}-{name}.log"));
        let file = std::fs::File::create(&log).unwrap();
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", ns]).arg(bin(name)).args(args);
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd
            .env("ROS_DISTRO", "jazzy")
            .env("RUST_LOG", "info,rustdds=error,ros2_client=error")
            .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .env_remove("RLSHAP_LOOPBACK")
            .stdin(Stdio::null())
            .stdout(file.try_clone().unwrap())
            .stderr(file)
            .spawn()
            .unwrap();
        Proc { child, log }
    }

    fn output(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    fn signal(&self, sig: &str) {
        let _ = Command::new("kill")
            .args([&format!("-{sig}"), &self.child.id().to_string()])
            .status();
    }

    fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Ok(Some(st)) = self.child.try_wait() {
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// SIGINT, then the exit status (SIGKILL after `timeout`).
    fn stop(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        self.signal("INT");
        let st = self.wait(timeout);
        if st.is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        st
    }

    /// Waits until the output contains `needle` `count` times; the time it did.
    fn wait_for(&self, needle: &str, count: usize, timeout: Duration) -> Option<Instant> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self.output().matches(needle).count() >= count {
                return Some(Instant::now());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The explainer's method: exact in the full bar; else the amortized explainer, as fast as
/// DeepSHAP but faithful (DeepSHAP on the shipped actor cancels, and explainer_node rightly
/// warns about it).
fn method() -> &'static str {
    if std::env::var("RLSHAP_HOSTS_FULL").is_ok_and(|v| v == "1") {
        "exact"
    } else {
        "amortized"
    }
}

/// What the bag holds, by step.
#[derive(Default)]
struct Recorded {
    states: BTreeMap<u32, Vec<(VehicleState, u64)>>,
    previews: BTreeMap<u32, usize>,
    commands: BTreeMap<u32, usize>,
    /// step → (explanation, receive time)
    explanations: BTreeMap<u32, Vec<(Explanation, u64)>>,
    diagnostics: Vec<DiagnosticArray>,
    /// Steps in recorded order, per topic (state, preview, command, explanation).
    order: [Vec<u32>; 4],
}

fn read_bag(bag: &Path) -> Recorded {
    let t = Topics::default();
    let mut r = Recorded::default();
    let msgs = rlshap_bag::Bag::open(bag)
        .unwrap_or_else(|e| panic!("{}: {e}", bag.display()))
        .messages()
        .unwrap();
    for m in msgs {
        use rlshap_msgs::cdr::decode;
        if m.topic == t.state {
            let s: VehicleState = decode(&m.data).unwrap();
            r.order[0].push(s.step);
            r.states
                .entry(s.step)
                .or_default()
                .push((s, m.publish_time));
        } else if m.topic == t.preview {
            let p: SpeedLimitPreview = decode(&m.data).unwrap();
            r.order[1].push(p.step);
            *r.previews.entry(p.step).or_default() += 1;
        } else if m.topic == t.command {
            let c: AccelerationCommand = decode(&m.data).unwrap();
            r.order[2].push(c.step);
            *r.commands.entry(c.step).or_default() += 1;
        } else if m.topic == t.explanation {
            let e: Explanation = decode(&m.data).unwrap();
            r.order[3].push(e.step);
            r.explanations
                .entry(e.step)
                .or_default()
                .push((e, m.log_time));
        } else if m.topic == t.diagnostics {
            r.diagnostics.push(decode(&m.data).unwrap());
        }
    }
    r
}

impl Recorded {
    fn terminal_step(&self) -> Option<u32> {
        self.states
            .values()
            .flatten()
            .find(|(s, _)| s.terminated || s.truncated)
            .map(|(s, _)| s.step)
    }

    /// State publication → explanation received, per explained step (ms): p50, p99.
    fn latency_ms(&self) -> (f64, f64) {
        let mut l: Vec<f64> = self
            .explanations
            .iter()
            .filter_map(|(step, e)| {
                let (_, published) = self.states.get(step)?.first()?;
                Some((e[0].1 as f64 - *published as f64) / 1e6)
            })
            .collect();
        if l.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        l.sort_by(f64::total_cmp);
        let q = |p: f64| l[((l.len() - 1) as f64 * p).round() as usize];
        (q(0.5), q(0.99))
    }

    /// Diagnostics values of `node`'s last status.
    fn last_diag(&self, node: &str) -> Option<BTreeMap<String, String>> {
        self.diagnostics
            .iter()
            .flat_map(|d| &d.status)
            .rev()
            .find(|s| s.name == node)
            .map(|s| {
                s.values
                    .iter()
                    .map(|kv| (kv.key.clone(), kv.value.clone()))
                    .collect()
            })
    }
}

/// A number after `key` in a log line such as "missed 3 states" or "command timeouts 4".
fn count_after(log: &str, key: &str) -> Option<u64> {
    let at = log.rfind(key)? + key.len();
    log[at..]
        .split(|c: char| !c.is_ascii_digit())
        .find(|s| !s.is_empty())?
        .parse()
        .ok()
}

/// Checks that every step of a finished lockstep route has exactly one state, preview,
/// command and explanation in the bag, in order; returns the number of steps.
fn assert_every_step_once(r: &Recorded, logs: &str) -> u32 {
    let n = r
        .terminal_step()
        .unwrap_or_else(|| panic!("the route did not finish\n{logs}"));
    for step in 0..=n {
        let states = r.states.get(&step).map_or(0, Vec::len);
        assert_eq!(states, 1, "states of step {step}\n{logs}");
        assert_eq!(r.previews.get(&step), Some(&1), "previews of step {step}");
    }
    for step in 0..n {
        assert_eq!(
            r.commands.get(&step),
            Some(&1),
            "commands of step {step}\n{logs}"
        );
        let e = r.explanations.get(&step).map_or(0, Vec::len);
        assert_eq!(e, 1, "explanations of step {step}\n{logs}");
    }
    assert!(!r.commands.contains_key(&n) && !r.explanations.contains_key(&n));
    for (k, order) in r.order.iter().enumerate() {
        assert!(
            order.windows(2).all(|w| w[0] < w[1]),
            "topic {k}: steps recorded out of order or twice"
        );
    }
    n
}

fn env_for(domain: u16, peers: Option<&str>) -> Vec<(&'static str, String)> {
    let mut env = vec![("ROS_DOMAIN_ID", domain.to_string())];
    if let Some(p) = peers {
        env.push(("ROS_STATIC_PEERS", p.to_string()));
    }
    env
}

/// sim_node + policy_node on host 0, explainer_node + recorder_node on host 1, a lockstep run
/// of the paper route with `loss` % of the packets each host sends dropped; stops the nodes
/// as the launcher does and returns the bag and everyone's output.
fn lockstep_across_hosts(
    tag: &str,
    multicast: bool,
    loss: u32,
    domain: u16,
) -> Option<(Recorded, String, String, String)> {
    let hosts = Hosts::new(tag, 2, multicast)?;
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    let (pa, pb) = if multicast {
        (None, None)
    } else {
        (Some(hosts.addr(1)), Some(hosts.addr(0)))
    };
    let (ea, eb) = (
        env_for(domain, pa.as_deref()),
        env_for(domain, pb.as_deref()),
    );
    let mut recorder = Proc::start(
        hosts.ns(1),
        "recorder_node",
        &["--output", bag.to_str().unwrap()],
        &eb,
        dir.path(),
    );
    let mut explainer = Proc::start(
        hosts.ns(1),
        "explainer_node",
        &["--method", method()],
        &eb,
        dir.path(),
    );
    let mut policy = Proc::start(hosts.ns(0), "policy_node", &[], &ea, dir.path());
    // sim_node last, as the launch file starts it. The loss starts with the first step: at
    // 40 % loss discovery itself can take seconds, and sim_node's start gate checks only its
    // own matches, not whether the explainer has learnt of sim_node's and policy_node's
    // writers yet (a volatile reader that learns of a writer late gets only what follows).
    let start = Instant::now();
    let mut sim = Proc::start(
        hosts.ns(0),
        "sim_node",
        &[
            "--preset",
            "paper",
            "--wait-subscribers",
            "3",
            "--linger-ms",
            "3000",
        ],
        &ea,
        dir.path(),
    );
    if loss > 0 {
        assert!(
            sim.wait_for("driving 1 episode", 1, Duration::from_secs(60))
                .is_some(),
            "{}",
            sim.output()
        );
        hosts.loss(0, loss);
        hosts.loss(1, loss);
    }
    let st = sim.wait(Duration::from_secs(300));
    let secs = start.elapsed().as_secs_f64();
    // As the launcher stops them: policy, explainer (drains its queue), then the recorder.
    let pst = policy.stop(Duration::from_secs(20));
    let est = explainer.stop(Duration::from_secs(120));
    let rst = recorder.stop(Duration::from_secs(20));
    let (sim_log, ex_log, rec_log) = (sim.output(), explainer.output(), recorder.output());
    let logs = format!(
        "sim_node:\n{sim_log}\npolicy_node:\n{}\nexplainer_node:\n{ex_log}\nrecorder_node:\n{rec_log}",
        policy.output()
    );
    assert!(st.is_some_and(|s| s.success()), "sim_node: {st:?}\n{logs}");
    for (name, s) in [("policy", pst), ("explainer", est), ("recorder", rst)] {
        assert!(s.is_some_and(|s| s.success()), "{name}: {s:?}\n{logs}");
    }
    let r = read_bag(&bag);
    let (p50, p99) = r.latency_ms();
    eprintln!(
        "REPORT lockstep across hosts, multicast {}, {loss} % loss both directions, {}: {} steps explained of {:?}, explanation latency p50 {p50:.1} ms p99 {p99:.1} ms, samples lost: explainer missed {:?}/{:?}/{:?} (states/previews/commands), recorder {}; run {secs:.1} s",
        if multicast { "on" } else { "off (ROS_STATIC_PEERS)" },
        method(),
        r.explanations.len(),
        r.terminal_step(),
        count_after(&ex_log, "missed "),
        count_after(&ex_log, "states, "),
        count_after(&ex_log, "previews, "),
        if rec_log.contains("never arrived") { "missed states (see its log)" } else { "missed none" },
    );
    let _ = policy;
    Some((r, logs, ex_log, sim_log))
}

#[test]
fn lockstep_across_two_hosts_over_multicast_records_every_step_once() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some((r, logs, ex_log, sim_log)) = lockstep_across_hosts("m", true, 0, 91) else {
        return;
    };
    let n = assert_every_step_once(&r, &logs);
    assert!(n > 700, "{n} steps");
    assert!(
        ex_log.contains(&format!("stopping: {n} explained, 0 dropped")),
        "{ex_log}"
    );
    assert!(
        ex_log.contains("missed 0 states, 0 previews, 0 commands"),
        "{ex_log}"
    );
    assert!(sim_log.contains("commands ignored 0,"), "{sim_log}");
    // Our nodes warn about nothing, and neither does the DDS stack.
    assert!(!logs.contains(" WARN "), "{logs}");
    assert!(!logs.contains(" ERROR "), "{logs}");
}

#[test]
fn lockstep_across_two_hosts_with_static_peers_and_40_percent_loss_loses_nothing() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // RLSHAP_HOSTS_MULTICAST=1: the same over multicast instead of static peers.
    let multicast = std::env::var("RLSHAP_HOSTS_MULTICAST").is_ok_and(|v| v == "1");
    let Some((r, logs, ex_log, _)) = lockstep_across_hosts("s", multicast, 40, 92) else {
        return;
    };
    let n = assert_every_step_once(&r, &logs);
    assert!(n > 700, "{n} steps");
    assert!(
        ex_log.contains(&format!("stopping: {n} explained, 0 dropped")),
        "{ex_log}"
    );
    assert!(
        ex_log.contains("missed 0 states, 0 previews, 0 commands"),
        "{ex_log}"
    );
    assert!(
        multicast || logs.contains("SUBNET + static peers 198.18."),
        "{logs}"
    );
}

/// Realtime at 10 Hz with sim_node alone on host 0: a 3 s partition in each direction (host 1's
/// commands dropped, then host 0's states dropped): the command timeout fires and is in
/// /diagnostics, and commands are back within 1 s of the partition healing.
#[test]
fn realtime_partitions_fire_the_command_timeout_and_commands_resume_after_healing() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(hosts) = Hosts::new("r", 2, true) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    let env = env_for(93, None);
    let mut recorder = Proc::start(
        hosts.ns(1),
        "recorder_node",
        &["--output", bag.to_str().unwrap()],
        &env,
        dir.path(),
    );
    let mut explainer = Proc::start(
        hosts.ns(1),
        "explainer_node",
        &["--method", method()],
        &env,
        dir.path(),
    );
    let mut policy = Proc::start(hosts.ns(1), "policy_node", &[], &env, dir.path());
    let mut sim = Proc::start(
        hosts.ns(0),
        "sim_node",
        &[
            "--preset",
            "paper",
            "--mode",
            "realtime",
            "--max-steps",
            "160",
            "--wait-subscribers",
            "3",
        ],
        &env,
        dir.path(),
    );
    assert!(
        sim.wait_for("driving 1 episode", 1, Duration::from_secs(30))
            .is_some(),
        "{}",
        sim.output()
    );
    let mut report = Vec::new();
    for (k, (host, what)) in [(1usize, "commands"), (0, "states")]
        .into_iter()
        .enumerate()
    {
        std::thread::sleep(Duration::from_secs(3));
        let cut = Instant::now();
        hosts.partition(host);
        let fired = sim.wait_for("no valid command for", k + 1, Duration::from_secs(3));
        let remaining = Duration::from_secs(3).saturating_sub(cut.elapsed());
        std::thread::sleep(remaining);
        hosts.clear(host);
        let healed = Instant::now();
        let back = sim.wait_for("commands are back", k + 1, Duration::from_secs(5));
        let fired = fired.map(|t| t.duration_since(cut).as_secs_f64() * 1e3);
        let back = back.map(|t| t.duration_since(healed).as_secs_f64() * 1e3);
        report.push(format!(
            "3 s partition of host {host}'s output ({what} lost): timeout after {fired:.0?} ms, commands back {back:.0?} ms after healing"
        ));
        assert!(
            fired.is_some(),
            "the command timeout did not fire\n{}",
            sim.output()
        );
        assert!(
            back.is_some_and(|ms| ms < 1000.0),
            "commands not back within 1 s of healing: {back:?}\n{}",
            sim.output()
        );
    }
    let st = sim.wait(Duration::from_secs(60));
    let pst = policy.stop(Duration::from_secs(20));
    let est = explainer.stop(Duration::from_secs(120));
    let rst = recorder.stop(Duration::from_secs(20));
    let sim_log = sim.output();
    assert!(st.is_some_and(|s| s.success()), "{sim_log}");
    assert!(pst.is_some() && est.is_some() && rst.is_some_and(|s| s.success()));
    let r = read_bag(&bag);
    // /diagnostics said so: sim_node reported the timeout while it lasted.
    let timeout_reports = r
        .diagnostics
        .iter()
        .flat_map(|d| &d.status)
        .filter(|s| s.name == "sim_node" && s.message == "command timeout")
        .count();
    assert!(
        timeout_reports >= 2,
        "{timeout_reports} timeout reports in /diagnostics"
    );
    let timeouts = count_after(&sim_log, "command timeouts ").unwrap();
    assert!(
        timeouts >= 40,
        "{timeouts} ticks without a command\n{sim_log}"
    );
    assert_eq!(
        r.last_diag("sim_node")
            .and_then(|v| v.get("command_timeouts").cloned()),
        Some(timeouts.to_string())
    );
    let n = r.terminal_step().expect("the episode ended");
    for step in 0..=n {
        assert_eq!(
            r.states.get(&step).map_or(0, Vec::len),
            1,
            "states of step {step}"
        );
    }
    let (p50, p99) = r.latency_ms();
    eprintln!(
        "REPORT realtime 10 Hz across hosts, {}: {}; {} steps explained of {n}, explanation latency p50 {p50:.1} ms p99 {p99:.1} ms, commands timed out {timeouts} ticks, commands ignored (stale, repaired after healing) {:?}, samples lost: explainer missed {:?} states",
        method(),
        report.join("; "),
        r.explanations.len(),
        count_after(&sim_log, "commands ignored "),
        count_after(&explainer.output(), "missed "),
    );
}

/// Lockstep with sim_node alone on host 0: policy_node on host 1 is killed with SIGKILL
/// mid-route and started again; sim_node re-sends the state and the route completes.
#[test]
fn a_policy_killed_on_the_other_host_and_restarted_resumes_the_route() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(hosts) = Hosts::new("k", 2, true) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    let env = env_for(94, None);
    let mut recorder = Proc::start(
        hosts.ns(1),
        "recorder_node",
        &["--output", bag.to_str().unwrap()],
        &env,
        dir.path(),
    );
    let mut policy = Proc::start(hosts.ns(1), "policy_node", &[], &env, dir.path());
    let mut sim = Proc::start(
        hosts.ns(0),
        "sim_node",
        &[
            "--preset",
            "paper",
            "--episodes",
            "8",
            "--wait-subscribers",
            "2",
            "--resend-ms",
            "300",
            "--linger-ms",
            "2000",
        ],
        &env,
        dir.path(),
    );
    assert!(sim
        .wait_for("driving 8 episode", 1, Duration::from_secs(30))
        .is_some());
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        sim.child.try_wait().unwrap().is_none(),
        "the route ended too early"
    );
    policy.signal("KILL");
    let _ = policy.wait(Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(800));
    let mut policy2 = Proc::start(hosts.ns(1), "policy_node", &[], &env, dir.path());
    let st = sim.wait(Duration::from_secs(120));
    let sim_log = sim.output();
    let _ = policy2.stop(Duration::from_secs(20));
    let rst = recorder.stop(Duration::from_secs(20));
    assert!(
        st.is_some_and(|s| s.success()),
        "{sim_log}\n{}",
        policy2.output()
    );
    assert!(rst.is_some_and(|s| s.success()), "{}", recorder.output());
    let resent = count_after(&sim_log, "states re-sent ").unwrap();
    assert!(resent >= 1, "{sim_log}");
    assert!(sim_log.contains("done: 8 episode(s)"), "{sim_log}");
    // Every step of every episode was commanded and recorded (the step under way when the
    // policy died twice at most: its state re-sent, and maybe answered by both policies).
    let mut by_episode: BTreeMap<(u32, u32), usize> = BTreeMap::new();
    let t = Topics::default();
    for m in rlshap_bag::Bag::open(&bag).unwrap().messages().unwrap() {
        if m.topic == t.command {
            let c: AccelerationCommand = rlshap_msgs::cdr::decode(&m.data).unwrap();
            *by_episode.entry((c.episode, c.step)).or_default() += 1;
        }
    }
    let steps_per_episode = 749;
    for e in 0..8 {
        for step in 0..steps_per_episode {
            let k = by_episode.get(&(e, step)).copied().unwrap_or(0);
            assert!(
                (1..=2).contains(&k),
                "episode {e} step {step}: {k} commands"
            );
        }
    }
    let twice = by_episode.values().filter(|k| **k > 1).count();
    eprintln!(
        "REPORT SIGKILL of policy_node on the other host, restarted 0.8 s later: 8 episodes finished, {} steps commanded, states re-sent {resent}, steps commanded twice {twice}",
        by_episode.len()
    );
}

#[test]
fn lockstep_across_two_hosts_without_multicast_finds_the_static_peers() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some((r, logs, ex_log, _)) = lockstep_across_hosts("p", false, 0, 95) else {
        return;
    };
    let n = assert_every_step_once(&r, &logs);
    assert!(n > 700, "{n} steps");
    assert!(
        ex_log.contains("missed 0 states, 0 previews, 0 commands"),
        "{ex_log}"
    );
    assert!(logs.contains("SUBNET + static peers 198.18."), "{logs}");
}
