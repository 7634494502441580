//! Bag writer throughput for the explanation topic: real `longicontrol_msgs/msg/Explanation`
//! CDR payloads (the 749 of the committed `bags/paper_route`, cycled) written through
//! [`BagWriter`] with the recorder's defaults (768 KiB chunks, no split), uncompressed (the
//! recorder's default) and zstd, into a fresh bag on the target's file system, `finish()`
//! included. Reported twice: messages per second and payload bytes per second.
//! Run: `cargo bench -p rlshap-bag --bench writer`.

#![allow(clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rlshap_bag::{offered_qos_yaml, Bag, BagOptions, BagWriter, Compression, TopicSpec};
use rlshap_msgs::{schema_text, type_hash, Explanation, RosMsg};
use std::path::Path;
use std::time::{Duration, Instant};

/// Messages per bag: about 4 s of the suite at 100x real time (5 topics, 10 steps/s).
const MESSAGES: usize = 20_000;
const TOPIC: &str = "/longicontrol/explanation";

fn payloads() -> Vec<Vec<u8>> {
    let bag = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bags/paper_route");
    let p: Vec<Vec<u8>> = Bag::open(&bag)
        .unwrap()
        .messages()
        .unwrap()
        .into_iter()
        .filter(|m| m.topic == TOPIC)
        .map(|m| m.data)
        .collect();
    assert!(
        p.len() > 700,
        "{} explanations in {}",
        p.len(),
        bag.display()
    );
    p
}

fn write_bag(dir: &Path, compression: Compression, payloads: &[Vec<u8>]) {
    let mut w = BagWriter::create(BagOptions {
        compression,
        ..BagOptions::new(dir)
    })
    .unwrap();
    w.add_topic(TopicSpec {
        name: TOPIC.into(),
        type_name: Explanation::TYPE_NAME.into(),
        schema: schema_text(Explanation::TYPE_NAME).unwrap(),
        type_hash: type_hash(Explanation::TYPE_NAME).unwrap(),
        qos_yaml: offered_qos_yaml(10, true, false),
    })
    .unwrap();
    let t0 = 1_766_000_000_000_000_000u64;
    for k in 0..MESSAGES {
        let t = t0 + k as u64 * 2_000_000;
        w.write(TOPIC, t + 150_000, t, &payloads[k % payloads.len()])
            .unwrap();
    }
    w.finish().unwrap();
}

fn bench(c: &mut Criterion) {
    let payloads = payloads();
    let bytes: u64 = (0..MESSAGES)
        .map(|k| payloads[k % payloads.len()].len() as u64)
        .sum();
    println!(
        "payload: {} explanations, mean {:.0} bytes",
        payloads.len(),
        bytes as f64 / MESSAGES as f64
    );
    let tmp = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let mut n = 0u64;
    for (unit, throughput) in [
        ("msgs", Throughput::Elements(MESSAGES as u64)),
        ("bytes", Throughput::Bytes(bytes)),
    ] {
        let mut g = c.benchmark_group(format!("bag_writer_explanation_{unit}"));
        g.throughput(throughput);
        g.sample_size(10);
        g.warm_up_time(Duration::from_millis(500));
        g.measurement_time(Duration::from_secs(3));
        for (name, compression) in [("none", Compression::None), ("zstd", Compression::Zstd)] {
            g.bench_function(name, |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        n += 1;
                        let dir = tmp.path().join(format!("bag{n}"));
                        let start = Instant::now();
                        write_bag(&dir, compression, &payloads);
                        total += start.elapsed();
                        std::fs::remove_dir_all(&dir).unwrap();
                    }
                    total
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
