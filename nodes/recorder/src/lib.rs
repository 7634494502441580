//! `recorder_node`: subscribes to the suite's topics without decoding them and writes every
//! payload, exactly as received, to a rosbag2 (Jazzy) bag: `metadata.yaml` plus MCAP files.
//! `log_time` is the receive time, `publish_time` the source timestamp. The bag is finalized
//! (summary, indexes, metadata.yaml) on SIGINT and SIGTERM; a killed recorder leaves complete
//! chunks that `rlshap bag recover` restores.

use anyhow::{anyhow, bail, Context, Result};
use clap::{Parser, ValueEnum};
use rlshap_bag::{offered_qos_yaml, BagOptions, BagWriter, Compression, TopicSpec};
use rlshap_msgs::{
    schema_text, type_hash, AccelerationCommand, Clock, DiagnosticArray, Explanation, MonitorEvent,
    RosMsg, SpeedLimitPreview, VehicleState,
};
use rlshap_node::qos::{clock_profile, diagnostics_profile, QosDurability, QosReliability};
use rlshap_node::raw::RawSub;
use rlshap_node::ros_log;
use rlshap_node::shutdown::Shutdown;
use rlshap_node::{NodeArgs, QosArgs, RosNode, Topics};
use ros2_client::dds::rustdds::mio1;
use ros2_client::qos::History;
use ros2_client::ros2::LogLevel;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompressionArg {
    None,
    Zstd,
    Lz4,
}

/// Records the suite to a rosbag2 MCAP bag.
#[derive(Debug, Parser)]
#[command(name = "recorder_node", version, about)]
pub struct Args {
    /// Bag directory to create (must not exist, or be empty); `{time}` is replaced by the start
    /// time (UTC, YYYYMMDD_HHMMSS).
    #[arg(long, short, default_value = "bags/rlshap_{time}")]
    pub output: String,
    /// Topics to record (default: all of the suite's, /clock and /diagnostics).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = CompressionArg::None)]
    pub compression: CompressionArg,
    /// Chunk size in bytes.
    #[arg(long, default_value_t = 768 * 1024)]
    pub chunk_size: u64,
    /// Start a new MCAP file after this many bytes.
    #[arg(long)]
    pub max_bag_size: Option<u64>,
    /// Start a new MCAP file after this many seconds.
    #[arg(long)]
    pub max_bag_duration: Option<f64>,
    /// On shutdown (SIGINT/SIGTERM), keep recording until every matched publisher of the
    /// recorded topics is gone (its node exited), or nothing arrived for this long (ms)...
    #[arg(long, default_value_t = 1000)]
    pub quiet_ms: u64,
    /// ... or at most this long (seconds) after the signal.
    #[arg(long, default_value_t = 10.0)]
    pub stop_timeout_s: f64,
    /// History depth of the recorder's own readers (keep-last), for every topic: a deep
    /// history lets it fall behind briefly (a slow disk, a burst at many times real time, the
    /// samples released at once after a loss on the network is repaired) without losing
    /// samples; the default is the suite's reader depth (`rlshap_node::qos::READER_DEPTH`).
    /// The QoS written into the bag stays the publishers' (`--qos-*`).
    #[arg(long, default_value_t = rlshap_node::qos::READER_DEPTH as u32, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub reader_depth: u32,
    #[command(flatten)]
    pub node: NodeArgs,
}

fn spec<T: RosMsg>(
    topic: &str,
    depth: usize,
    reliable: bool,
    transient: bool,
) -> Result<TopicSpec> {
    Ok(TopicSpec {
        name: topic.to_string(),
        type_name: T::TYPE_NAME.to_string(),
        schema: schema_text(T::TYPE_NAME)?,
        type_hash: type_hash(T::TYPE_NAME)?,
        qos_yaml: offered_qos_yaml(depth, reliable, transient),
    })
}

/// The known topics and how they are published.
fn known_topics(t: &Topics, q: &QosArgs) -> Result<Vec<(TopicSpec, ros2_client::QosProfile)>> {
    let (d, rel, tl) = (
        q.qos_depth as usize,
        q.qos_reliability == QosReliability::Reliable,
        q.qos_durability == QosDurability::TransientLocal,
    );
    let suite = q.profile();
    Ok(vec![
        (spec::<VehicleState>(&t.state, d, rel, tl)?, suite.clone()),
        (
            spec::<SpeedLimitPreview>(&t.preview, d, rel, tl)?,
            suite.clone(),
        ),
        (
            spec::<AccelerationCommand>(&t.command, d, rel, tl)?,
            suite.clone(),
        ),
        (
            spec::<Explanation>(&t.explanation, d, rel, tl)?,
            suite.clone(),
        ),
        (spec::<MonitorEvent>(&t.monitor_event, d, rel, tl)?, suite),
        (spec::<Clock>(&t.clock, 1, true, false)?, clock_profile()),
        (
            spec::<DiagnosticArray>(&t.diagnostics, 10, true, false)?,
            diagnostics_profile(),
        ),
    ])
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// `YYYYMMDD_HHMMSS` (UTC) of a UNIX time in seconds.
fn utc_stamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}_{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

pub fn run(args: Args, shutdown: Shutdown) -> Result<()> {
    if !(args.stop_timeout_s.is_finite() && (0.0..=3600.0).contains(&args.stop_timeout_s)) {
        bail!("--stop-timeout-s must be within [0, 3600] seconds");
    }
    let topics = args.node.topics()?;
    let known = known_topics(&topics, &args.node.qos)?;
    let selected: Vec<(TopicSpec, ros2_client::QosProfile)> = if args.topics.is_empty() {
        known
    } else {
        let mut v = Vec::new();
        for t in &args.topics {
            match known.iter().find(|(s, _)| &s.name == t) {
                Some(k) => v.push(k.clone()),
                None => bail!(
                    "unknown topic '{t}' (the recorder knows: {})",
                    known
                        .iter()
                        .map(|(s, _)| s.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            }
        }
        v
    };
    let dir = PathBuf::from(
        args.output
            .replace("{time}", &utc_stamp(now_ns() / 1_000_000_000)),
    );
    let compression = match args.compression {
        CompressionArg::None => Compression::None,
        CompressionArg::Zstd => Compression::Zstd,
        CompressionArg::Lz4 => Compression::Lz4,
    };
    let opts = BagOptions {
        dir: dir.clone(),
        compression,
        chunk_size: args.chunk_size,
        split_bytes: args.max_bag_size,
        split_duration_ns: args
            .max_bag_duration
            .filter(|d| *d > 0.0)
            .map(|d| (d * 1e9) as u64),
    };
    // Past a file size limit, a write must fail (EFBIG) like on a full disk, not kill us.
    let file_too_large =
        Shutdown::catch_file_size_limit().context("catching SIGXFSZ (file size limit)")?;
    let mut bag = BagWriter::create(opts).map_err(|e| anyhow!("{e}"))?;

    let ros = RosNode::with_args("recorder_node", &args.node)?;
    let dp = ros.participant();
    let poll = mio1::Poll::new().context("creating a poll")?;
    let mut subs = Vec::new();
    let reader_history = History::KeepLast {
        depth: args.reader_depth as usize,
    };
    for (i, (spec, qos)) in selected.into_iter().enumerate() {
        let qos = qos.history(reader_history);
        let mut sub = RawSub::new(&dp, &spec.name, &spec.type_name, &qos)?;
        sub.register(&poll, i)?;
        bag.add_topic(spec).map_err(|e| anyhow!("{e}"))?;
        subs.push(sub);
    }
    let mut poll = poll;
    let mut events = mio1::Events::with_capacity(64);
    ros_log!(
        ros,
        LogLevel::Info,
        "recording {} topics to {}",
        subs.len(),
        dir.display()
    );

    // Gaps in the vehicle states' steps: samples that never arrived (RustDDS does not report
    // lost samples itself).
    let mut state_seq = rlshap_node::seq::StepSeq::new();
    let mut failure: Option<String> = None;
    let mut stop_since: Option<Instant> = None;
    let mut last_msg = Instant::now();
    let quiet = Duration::from_millis(args.quiet_ms);
    let bound = Duration::from_secs_f64(args.stop_timeout_s);
    let mut final_drain = false;
    loop {
        if final_drain {
            break;
        }
        if shutdown.requested() {
            // Nothing published before the nodes exit is lost: when everything is stopped at
            // once (`ros2 launch`, kill -INT of every node), the explainer may still be
            // publishing. Stop when every publisher is gone, after a quiet spell (a publisher
            // that stays), or at the bound.
            let since = *stop_since.get_or_insert_with(Instant::now);
            let matched: Vec<(String, usize)> = subs
                .iter_mut()
                .map(|s| (s.topic.clone(), s.remote_writers(&dp)))
                .filter(|(_, n)| *n > 0)
                .collect();
            let writers: usize = matched.iter().map(|(_, n)| n).sum();
            let quiet_for = last_msg.max(since).elapsed();
            if writers == 0 {
                final_drain = true;
            } else if quiet_for >= quiet {
                tracing::info!(
                    "{writers} publishers still matched but quiet for {} ms: finishing",
                    quiet.as_millis()
                );
                final_drain = true;
            } else if since.elapsed() >= bound {
                ros.log(
                    LogLevel::Warn,
                    &format!("publishers still matched and sending {:.1} s after the stop signal ({matched:?}): finishing the bag now", bound.as_secs_f64()),
                );
                final_drain = true;
            }
        }
        let _ = poll.poll(&mut events, Some(Duration::from_millis(20)));
        for sub in &subs {
            for s in sub.drain() {
                let log_time = now_ns();
                last_msg = Instant::now();
                if sub.topic == topics.state {
                    if let Ok(m) = rlshap_msgs::cdr::decode::<VehicleState>(&s.data) {
                        let key = rlshap_node::StepKey {
                            episode: m.episode,
                            step: m.step,
                        };
                        if let rlshap_node::seq::Seen::Gap(n) = state_seq.observe(key) {
                            ros.log(
                                LogLevel::Warn,
                                &format!(
                                    "{n} vehicle state(s) before episode {} step {} never arrived",
                                    key.episode, key.step
                                ),
                            );
                        }
                    }
                }
                if let Err(e) = bag.write(
                    &sub.topic,
                    log_time,
                    s.source_time_ns.unwrap_or(log_time),
                    &s.data,
                ) {
                    failure = Some(e.to_string());
                    break;
                }
            }
            if failure.is_some() {
                break;
            }
        }
        if failure.is_some() {
            break;
        }
    }
    if state_seq.faulty() {
        ros.log(
            LogLevel::Warn,
            &format!(
                "{} vehicle states never arrived, {} out of order: the bag misses them",
                state_seq.missed, state_seq.out_of_order
            ),
        );
    }
    let count = bag.message_count();
    let file = bag
        .current_file()
        .map_or_else(|| dir.display().to_string(), |f| f.display().to_string());
    if let Some(f) = &mut failure {
        if file_too_large.load(std::sync::atomic::Ordering::Relaxed) {
            f.push_str(" (the file size limit, RLIMIT_FSIZE, was reached)");
        }
        ros_log!(
            ros,
            LogLevel::Error,
            "writing failed after {count} messages: {f}"
        );
    }
    // Finalize even after a write failure: what was written stays readable.
    let finished = bag.finish();
    match (&failure, finished) {
        (None, Ok(meta)) => {
            ros_log!(ros, LogLevel::Info, "bag written: {} ({} messages, {:.1} s)", dir.display(), meta.message_count, meta.duration_ns as f64 / 1e9);
            println!("bag: {}", dir.display());
            Ok(())
        }
        (Some(f), Ok(_)) => Err(anyhow!("recording to {} stopped: {f}; the bag holds the {count} messages before the failure", dir.display())),
        (Some(f), Err(e)) => Err(anyhow!("recording to {} stopped: {f}; finishing the bag also failed: {e}; the complete chunks are kept: make room, then run `rlshap bag recover {file} --out <new bag dir>`", dir.display())),
        (None, Err(e)) => Err(anyhow!("finishing {}: {e}; the complete chunks are kept: make room, then run `rlshap bag recover {file} --out <new bag dir>`", dir.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps() {
        assert_eq!(utc_stamp(0), "19700101_000000");
        assert_eq!(utc_stamp(1_798_000_000), "20261223_042640");
        assert_eq!(utc_stamp(951_782_400), "20000229_000000");
    }

    #[test]
    fn known_topics_have_schemas_and_hashes() {
        let k = known_topics(&Topics::default(), &QosArgs::default()).unwrap();
        assert_eq!(k.len(), 7);
        assert!(k.iter().all(|(s, _)| s.type_hash.starts_with("RIHS01_")
            && s.schema.contains("MSG: builtin_interfaces/Time")));
    }
}
