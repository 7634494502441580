//! Recorder throughput end to end over DDS (loopback, private domain): a publisher in this
//! process (ros2-client, reliable, volatile, keep-last 10 like the suite) sends
//! `longicontrol_msgs/msg/Explanation` messages (the committed `bags/paper_route`'s, renumbered)
//! to a `recorder_node` at increasing rates for a few seconds each; the bag is then read back
//! and the messages that landed are counted against the ones sent. Also the recorder's CPU
//! time (percent of one core). Run: `cargo bench -p rlshap --bench recorder` (about 45 s;
//! `RLSHAP_BENCH_SECS` sets the seconds per rate, default 3).
//!
//! The suite produces about five messages per 0.1 s step; recording at 100x real time needs
//! about 5,000 messages per second.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use rlshap_msgs::Explanation;
use rlshap_node::qos::QosArgs;
use rlshap_node::{RosNode, Topics};
use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const DOMAIN: u16 = 93;

fn cpu_ticks(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which is in parentheses): utime is the 12th, stime 13th.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

fn explanations() -> Vec<Explanation> {
    let bag = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bags/paper_route");
    let topic = Topics::default().explanation;
    rlshap_bag::Bag::open(&bag)
        .unwrap()
        .messages()
        .unwrap()
        .into_iter()
        .filter(|m| m.topic == topic)
        .map(|m| Explanation::decode_cdr(&m.data).unwrap())
        .collect()
}

struct Outcome {
    sent: u64,
    send_rate: f64,
    landed: u64,
    unique: u64,
    cpu_pct: f64,
}

/// One run: a fresh recorder (with `extra` arguments) and publisher; `rate` messages per second
/// (0: as fast as `publish` returns) for `secs`.
fn run(dir: &Path, msgs: &[Explanation], rate: u64, secs: f64, extra: &[&str]) -> Outcome {
    let topics = Topics::default();
    let bag = dir.join(format!("rate_{rate}"));
    let log = std::fs::File::create(dir.join(format!("rate_{rate}.log"))).unwrap();
    let mut rec: Child = Command::new(env!("CARGO_BIN_EXE_recorder_node"))
        .args([
            "--output",
            bag.to_str().unwrap(),
            "--topics",
            &topics.explanation,
        ])
        .args(extra)
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DISTRO", "jazzy")
        .env("RUST_LOG", "warn,rustdds=error,ros2_client=error")
        .stdin(Stdio::null())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .unwrap();
    let mut ros = RosNode::on_domain("bench_publisher", DOMAIN, true).unwrap();
    let publ = ros
        .publisher::<Explanation>(&topics.explanation, &QosArgs::default().profile())
        .unwrap();
    let t = Instant::now();
    while ros.subscribers(&publ) < 1 {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "recorder not matched"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500));
    let cpu0 = cpu_ticks(rec.id()).unwrap_or(0);
    let start = Instant::now();
    let mut sent = 0u64;
    loop {
        let el = start.elapsed().as_secs_f64();
        if el >= secs {
            break;
        }
        let due = if rate == 0 {
            sent + 50
        } else {
            (el * rate as f64) as u64
        };
        while sent < due {
            let mut m = msgs[sent as usize % msgs.len()].clone();
            m.episode = 0;
            m.step = sent as u32;
            if let Err(e) = publ.publish(m) {
                eprintln!("publish failed: {e:?}");
            }
            sent += 1;
        }
        if rate != 0 {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    let send_secs = start.elapsed().as_secs_f64();
    // Let the last samples arrive (and be repaired), then stop the recorder cleanly.
    std::thread::sleep(Duration::from_millis(500));
    let cpu1 = cpu_ticks(rec.id()).unwrap_or(0);
    let _ = Command::new("kill")
        .args(["-INT", &rec.id().to_string()])
        .status();
    let st = rec.wait().unwrap();
    assert!(st.success(), "recorder: {st:?}");
    drop(publ);
    drop(ros);
    let got = rlshap_bag::Bag::open(&bag).unwrap().messages().unwrap();
    let steps: BTreeSet<u32> = got
        .iter()
        .map(|m| {
            rlshap_msgs::cdr::decode::<Explanation>(&m.data)
                .unwrap()
                .step
        })
        .collect();
    std::fs::remove_dir_all(&bag).unwrap();
    Outcome {
        sent,
        send_rate: sent as f64 / send_secs,
        landed: got.len() as u64,
        unique: steps.len() as u64,
        cpu_pct: (cpu1 - cpu0) as f64 / 100.0 / (send_secs + 0.5) * 100.0,
    }
}

fn main() {
    // `cargo bench` passes --bench; any other argument filter is ignored.
    let msgs = explanations();
    let bytes: usize = msgs
        .iter()
        .map(|m| rlshap_msgs::cdr::encode(m).unwrap().len())
        .sum();
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let secs = std::env::var("RLSHAP_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0);
    println!(
        "recorder_node end to end: Explanation ({:.0} bytes mean), reliable keep-last 10, loopback, {secs} s per rate",
        bytes as f64 / msgs.len() as f64
    );
    // The recorder's default (its readers keep 1000 samples, the publisher 10), then readers
    // with the suite's keep-last 10: where losses happen when the recorder falls behind.
    for (what, extra, rates) in [
        (
            "recorder default (reader keep-last 1000)",
            &[][..],
            &[1_000, 2_000, 5_000, 7_500, 10_000, 20_000, 0][..],
        ),
        (
            "recorder reader keep-last 10 (--reader-depth 10)",
            &["--reader-depth", "10"][..],
            &[5_000, 10_000, 20_000, 0][..],
        ),
    ] {
        println!("{what}:");
        println!(
            "{:>10} {:>10} {:>10} {:>10} {:>8} {:>12}",
            "target/s", "sent/s", "sent", "in bag", "lost", "recorder CPU"
        );
        for &rate in rates {
            let o = run(dir.path(), &msgs, rate, secs, extra);
            assert_eq!(o.unique, o.landed, "duplicates in the bag");
            println!(
                "{:>10} {:>10.0} {:>10} {:>10} {:>7.2}% {:>11.0}%",
                if rate == 0 {
                    "max".to_string()
                } else {
                    rate.to_string()
                },
                o.send_rate,
                o.sent,
                o.landed,
                (o.sent - o.landed) as f64 / o.sent as f64 * 100.0,
                o.cpu_pct
            );
        }
    }
}
