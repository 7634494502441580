//! Bags written by [`BagWriter`] read back with the same counts, payloads and metadata.

#![allow(clippy::unwrap_used)]

use rlshap_bag::*;
use rlshap_msgs::{cdr, schema_text, type_hash, Clock, RosMsg, Time, VehicleState};

fn spec<T: RosMsg>(topic: &str) -> TopicSpec {
    TopicSpec {
        name: topic.into(),
        type_name: T::TYPE_NAME.into(),
        schema: schema_text(T::TYPE_NAME).unwrap(),
        type_hash: type_hash(T::TYPE_NAME).unwrap(),
        qos_yaml: offered_qos_yaml(10, true, false),
    }
}

fn write_bag(
    dir: &std::path::Path,
    n: u32,
    opts: impl FnOnce(BagOptions) -> BagOptions,
) -> BagMetadata {
    let mut w = BagWriter::create(opts(BagOptions::new(dir))).unwrap();
    w.add_topic(spec::<VehicleState>("/longicontrol/vehicle_state"))
        .unwrap();
    w.add_topic(spec::<Clock>("/clock")).unwrap();
    for k in 0..n {
        let t = 1_000_000_000 + k as u64 * 100_000_000;
        let s = VehicleState {
            step: k,
            velocity: k as f64 * 0.5,
            ..Default::default()
        };
        w.write(
            "/longicontrol/vehicle_state",
            t + 1000,
            t,
            &cdr::encode(&s).unwrap(),
        )
        .unwrap();
        w.write(
            "/clock",
            t + 500,
            t,
            &cdr::encode(&Clock {
                clock: Time::from_nanos(t),
            })
            .unwrap(),
        )
        .unwrap();
    }
    w.finish().unwrap()
}

#[test]
fn written_bags_read_back_with_counts_and_payloads() {
    for compression in [Compression::None, Compression::Zstd, Compression::Lz4] {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("run");
        let meta = write_bag(&dir, 50, |o| BagOptions { compression, ..o });
        assert_eq!(meta.message_count, 100);
        assert_eq!(meta.topics.len(), 2);
        let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        assert!(yaml.contains("compression_format: \"\""), "{yaml}");
        let bag = Bag::open(&dir).unwrap();
        assert_eq!(
            bag.metadata.as_ref().unwrap(),
            &BagMetadata::from_yaml(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap())
                .unwrap()
        );
        let msgs = bag.messages().unwrap();
        assert_eq!(msgs.len(), 100);
        let states: Vec<VehicleState> = msgs
            .iter()
            .filter(|m| m.topic.ends_with("vehicle_state"))
            .map(|m| cdr::decode(&m.data).unwrap())
            .collect();
        assert_eq!(
            states.iter().map(|s| s.step).collect::<Vec<_>>(),
            (0..50).collect::<Vec<_>>()
        );
        let topics = bag.topics().unwrap();
        assert_eq!(topics.iter().map(|t| t.count).sum::<u64>(), 100);
        assert!(topics
            .iter()
            .all(|t| t.spec.type_hash.starts_with("RIHS01_")));
        let c = check(&bag).unwrap();
        assert_eq!((c.messages, c.decoded), (100, 100), "{:?}", c.problems);
        // The bare MCAP file opens too.
        assert_eq!(
            Bag::open(&bag.files[0]).unwrap().messages().unwrap().len(),
            100
        );
    }
}

#[test]
fn splits_by_size_and_refuses_to_overwrite() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("split");
    let meta = write_bag(&dir, 400, |o| BagOptions {
        split_bytes: Some(20_000),
        chunk_size: 4096,
        ..o
    });
    assert!(meta.files.len() > 1, "{:?}", meta.files);
    assert_eq!(meta.files.iter().map(|f| f.message_count).sum::<u64>(), 800);
    assert_eq!(Bag::open(&dir).unwrap().messages().unwrap().len(), 800);
    assert!(BagWriter::create(BagOptions::new(&dir)).is_err());
}

#[test]
fn recover_keeps_every_complete_chunk_of_a_killed_writer() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("full");
    write_bag(&dir, 2000, |o| BagOptions {
        chunk_size: 8192,
        ..o
    });
    let file = dir.join("full_0.mcap");
    let bytes = std::fs::read(&file).unwrap();
    // Cut inside the data section: no summary, no footer, a partial last chunk.
    let cut = d.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    assert!(
        Bag::open(&cut).unwrap().messages().is_err(),
        "a truncated file reads as an error"
    );
    let out = d.path().join("recovered");
    let r = recover(&cut, &out).unwrap();
    assert!(r.recovered > 1000 && r.recovered < 4000, "{}", r.recovered);
    assert!(r.stopped_at.is_some());
    let back = Bag::open(&out).unwrap().messages().unwrap();
    assert_eq!(back.len() as u64, r.recovered);
    let orig = Bag::open(&dir).unwrap().messages().unwrap();
    assert_eq!(
        &orig[..back.len()],
        &back[..],
        "recovered messages are the originals, in order"
    );
}

#[test]
fn not_a_bag_and_garbage_are_clear_errors() {
    let d = tempfile::tempdir().unwrap();
    let e = Bag::open(d.path()).unwrap_err().to_string();
    assert!(e.contains("metadata.yaml"), "{e}");
    let junk = d.path().join("junk.mcap");
    std::fs::write(&junk, b"hello world").unwrap();
    assert!(Bag::open(&junk)
        .unwrap()
        .messages()
        .unwrap_err()
        .to_string()
        .contains("not an MCAP"));
    assert!(recover(&junk, &d.path().join("r")).is_err());
    assert!(Bag::open(&d.path().join("missing")).is_err());
}
