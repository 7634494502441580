//! `metadata.yaml` through the serde types: a round trip, the validation of paths and file
//! lists, and files written by rosbag2 itself (versions 4–8 from rosbag2's own test
//! resources; they are kept in the project's shared data, `shared/rosbag2_metadata/`, with
//! their provenance, or wherever `RLSHAP_ROSBAG2_METADATA` points).
#![allow(clippy::unwrap_used)]

use rlshap_bag::metadata::{MetadataFile, OfferedQos, Rosbag2Metadata};
use rlshap_bag::{offered_qos_yaml, BagMetadata, FileInfo, TopicMetadata};
use std::path::PathBuf;

fn sample() -> BagMetadata {
    BagMetadata {
        starting_time_ns: 1_797_437_644_226_578_688,
        duration_ns: 16_762_102_012,
        message_count: 3,
        topics: vec![TopicMetadata {
            name: "/clock".into(),
            type_name: "rosgraph_msgs/msg/Clock".into(),
            offered_qos_profiles: offered_qos_yaml(1, true, false),
            type_description_hash: "RIHS01_00".into(),
            message_count: 3,
        }],
        compression: String::new(),
        compression_mode: String::new(),
        files: vec![FileInfo {
            path: "run_0.mcap".into(),
            starting_time_ns: 1_797_437_644_226_578_688,
            duration_ns: 16_762_102_012,
            message_count: 3,
        }],
        version: 9,
        ros_distro: "jazzy".into(),
    }
}

#[test]
fn round_trips_through_the_rosbag2_schema() {
    let m = sample();
    let yaml = m.to_yaml().unwrap();
    assert_eq!(BagMetadata::from_yaml(&yaml).unwrap(), m);
    let f: MetadataFile = serde_saphyr::from_str(&yaml).unwrap();
    let info = &f.rosbag2_bagfile_information;
    assert_eq!(
        (info.version, info.storage_identifier.as_str()),
        (9, "mcap")
    );
    assert_eq!(info.relative_file_paths, ["run_0.mcap"]);
    // Version 9: the QoS profiles are a YAML list, not a string.
    let OfferedQos::Profiles(q) = &info.topics_with_message_count[0]
        .topic_metadata
        .offered_qos_profiles
    else {
        panic!("QoS as a string")
    };
    assert_eq!((q[0].history.as_str(), q[0].depth), ("keep_last", 1));
    assert_eq!(q[0].deadline.sec, 9_223_372_036);
    // The body stored in the MCAP metadata record is the same document without the key.
    let body: Rosbag2Metadata = serde_saphyr::from_str(&m.to_yaml_body().unwrap()).unwrap();
    assert_eq!(&body, info);
}

#[test]
fn paths_must_stay_in_the_bag_and_a_bag_needs_files() {
    for (path, ok) in [
        ("run_0.mcap", true),
        ("sub/run_0.mcap", true),
        ("./run_0.mcap", true),
        ("../run_0.mcap", false),
        ("sub/../../x.mcap", false),
        ("/etc/passwd", false),
        ("", false),
    ] {
        let mut m = sample();
        m.files[0].path = path.into();
        let r = BagMetadata::from_yaml(&m.to_yaml().unwrap());
        assert_eq!(r.is_ok(), ok, "{path:?}: {r:?}");
    }
    let mut m = sample();
    m.files.clear();
    let e = BagMetadata::from_yaml(&m.to_yaml().unwrap()).unwrap_err();
    assert!(matches!(e, rlshap_bag::MetadataError::NoFiles), "{e}");
    let e = BagMetadata::from_yaml("rosbag2_bagfile_information: [")
        .unwrap_err()
        .to_string();
    assert_eq!(e.lines().count(), 1, "{e}");
}

fn rosbag2_dir() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::env::var_os("RLSHAP_ROSBAG2_METADATA")
        .map(PathBuf::from)
        .into_iter()
        .chain(
            ["shared", "../shared", "../../shared"]
                .iter()
                .map(|s| root.join(s).join("rosbag2_metadata")),
        )
        .find(|p| p.is_dir())
}

#[test]
fn reads_metadata_written_by_rosbag2() {
    let Some(dir) = rosbag2_dir() else {
        eprintln!(
            "no rosbag2 metadata files (shared/rosbag2_metadata or RLSHAP_ROSBAG2_METADATA): skipped"
        );
        return;
    };
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path().join("metadata.yaml");
        if !p.is_file() {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        let f: MetadataFile =
            serde_saphyr::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let info = &f.rosbag2_bagfile_information;
        let m = BagMetadata::from_yaml(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!(m.version, info.version);
        assert_eq!(m.message_count, info.message_count);
        assert_eq!(m.files.len(), info.relative_file_paths.len());
        assert_eq!(m.topics.len(), info.topics_with_message_count.len());
        for t in &info.topics_with_message_count {
            // Versions before 9 store the QoS profiles as one YAML string.
            assert!(
                info.version >= 9
                    || matches!(
                        t.topic_metadata.offered_qos_profiles,
                        OfferedQos::Serialized(_)
                    ),
                "{}",
                p.display()
            );
        }
        // What rosbag2 wrote survives our serializer.
        let again: MetadataFile =
            serde_saphyr::from_str(&serde_saphyr::to_string(&f).unwrap()).unwrap();
        assert_eq!(again, f, "{}", p.display());
        eprintln!("{}: version {} read", p.display(), info.version);
        n += 1;
    }
    assert!(n >= 4, "{n} files in {}", dir.display());
}
