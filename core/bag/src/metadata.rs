//! `metadata.yaml` of a rosbag2 bag as serde types mirroring rosbag2's Jazzy schema (version
//! 9: `rosbag2_storage/yaml.hpp`), written and read through them with `serde-saphyr`; older
//! versions (4–8, which store `offered_qos_profiles` as a YAML string) are read too.
//!
//! [`BagMetadata`] is the summary the rest of the crate works with; [`Rosbag2Metadata`] is the
//! file's schema. Reading validates what a reader would otherwise trust: the file paths must
//! be plain relative names inside the bag directory, and a bag must list at least one file.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Component, Path};

/// The version of the metadata format this crate writes (Jazzy's).
pub const METADATA_VERSION: u32 = 9;

/// The whole `metadata.yaml`: one top-level key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetadataFile {
    pub rosbag2_bagfile_information: Rosbag2Metadata,
}

/// `rosbag2_storage::BagMetadata` as rosbag2 writes it (field order as rosbag2's encoder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rosbag2Metadata {
    pub version: u32,
    pub storage_identifier: String,
    pub duration: Duration,
    pub starting_time: StartingTime,
    pub message_count: u64,
    #[serde(default)]
    pub topics_with_message_count: Vec<TopicInformation>,
    /// Per-message or per-file compression by rosbag2's compressor (`""`: none; MCAP chunk
    /// compression is a storage option and leaves this empty).
    #[serde(default)]
    pub compression_format: String,
    /// `""`, `FILE` or `MESSAGE`.
    #[serde(default)]
    pub compression_mode: String,
    #[serde(default)]
    pub relative_file_paths: Vec<String>,
    /// Since version 5.
    #[serde(default)]
    pub files: Vec<FileInformation>,
    /// Since version 6; rosbag2 writes `~` when empty.
    #[serde(default)]
    pub custom_data: Option<BTreeMap<String, String>>,
    /// Since version 8.
    #[serde(default)]
    pub ros_distro: String,
}

/// `{nanoseconds: N}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    pub nanoseconds: u64,
}

/// `{nanoseconds_since_epoch: N}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StartingTime {
    pub nanoseconds_since_epoch: u64,
}

/// One entry of `topics_with_message_count`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicInformation {
    pub topic_metadata: Rosbag2TopicMetadata,
    pub message_count: u64,
}

/// `rosbag2_storage::TopicMetadata`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rosbag2TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    #[serde(default)]
    pub offered_qos_profiles: OfferedQos,
    /// Since version 7.
    #[serde(default)]
    pub type_description_hash: String,
}

/// `offered_qos_profiles`: a list of profiles (version 9) or, before, a YAML string of them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OfferedQos {
    Profiles(Vec<QosProfile>),
    Serialized(String),
}

impl Default for OfferedQos {
    fn default() -> OfferedQos {
        OfferedQos::Profiles(Vec::new())
    }
}

/// One offered QoS profile as Jazzy writes it (enums as lower-case names).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosProfile {
    pub history: String,
    pub depth: u64,
    pub reliability: String,
    pub durability: String,
    pub deadline: RosDuration,
    pub lifespan: RosDuration,
    pub liveliness: String,
    pub liveliness_lease_duration: RosDuration,
    pub avoid_ros_namespace_conventions: bool,
}

/// `{sec, nsec}` (infinite: 9223372036 s 854775807 ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RosDuration {
    pub sec: i64,
    pub nsec: u64,
}

/// `rosbag2_storage::FileInformation`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileInformation {
    pub path: String,
    pub starting_time: StartingTime,
    pub duration: Duration,
    pub message_count: u64,
}

/// A topic of the bag, in the crate's terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicMetadata {
    pub name: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// The offered QoS profiles as YAML text (a list).
    pub offered_qos_profiles: String,
    pub type_description_hash: String,
    pub message_count: u64,
}

/// A file of the bag.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileInfo {
    pub path: String,
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
}

/// What the crate reads from and writes to `metadata.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BagMetadata {
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
    pub topics: Vec<TopicMetadata>,
    /// rosbag2's `compression_format` (empty: MCAP chunk compression or none).
    pub compression: String,
    /// rosbag2's `compression_mode`.
    pub compression_mode: String,
    pub files: Vec<FileInfo>,
    /// `version` of the file read (9 for what this crate writes).
    pub version: u32,
    pub ros_distro: String,
}

/// The largest `metadata.yaml` read (rosbag2's are a few KiB).
pub const MAX_METADATA_BYTES: u64 = 16 << 20;

/// A `metadata.yaml` (or a channel's QoS YAML) that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum MetadataError {
    #[error("{}", one_line(&.0.to_string()))]
    Parse(#[source] Box<serde_saphyr::Error>),
    #[error("{}", one_line(&.0.to_string()))]
    Serialize(#[source] Box<serde_saphyr::SerializeError>),
    #[error("the bag lists no files (relative_file_paths is empty)")]
    NoFiles,
    #[error(
        "file path {0:?} leaves the bag directory (only relative paths inside it are allowed)"
    )]
    OutsideBag(String),
}

/// Parses the QoS YAML of a channel (`offered_qos_profiles`) into profiles.
pub fn parse_qos(yaml: &str) -> Result<Vec<QosProfile>, MetadataError> {
    if yaml.trim().is_empty() {
        return Ok(Vec::new());
    }
    serde_saphyr::from_str::<Vec<QosProfile>>(yaml).map_err(|e| MetadataError::Parse(Box::new(e)))
}

/// QoS profiles as the YAML text a channel stores.
pub fn qos_to_yaml(profiles: &[QosProfile]) -> String {
    if profiles.is_empty() {
        return String::new();
    }
    serde_saphyr::to_string(&profiles)
        .map(|s| s.trim_end().to_string())
        .unwrap_or_default()
}

/// The first line of a parser message (serde-saphyr appends a source snippet).
fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("invalid YAML")
        .trim_start_matches("error: ")
        .to_string()
}

/// A path of `metadata.yaml` must name a file inside the bag directory: relative, no `..`,
/// no root or drive prefix.
pub fn confined(path: &str) -> bool {
    !path.is_empty()
        && !path.contains('\0')
        && Path::new(path)
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
        && Path::new(path)
            .components()
            .any(|c| matches!(c, Component::Normal(_)))
}

impl BagMetadata {
    /// The rosbag2 schema of this metadata (version 9).
    pub fn to_rosbag2(&self) -> Rosbag2Metadata {
        Rosbag2Metadata {
            version: METADATA_VERSION,
            storage_identifier: "mcap".into(),
            duration: Duration {
                nanoseconds: self.duration_ns,
            },
            starting_time: StartingTime {
                nanoseconds_since_epoch: self.starting_time_ns,
            },
            message_count: self.message_count,
            topics_with_message_count: self
                .topics
                .iter()
                .map(|t| TopicInformation {
                    topic_metadata: Rosbag2TopicMetadata {
                        name: t.name.clone(),
                        type_name: t.type_name.clone(),
                        serialization_format: "cdr".into(),
                        offered_qos_profiles: OfferedQos::Profiles(
                            parse_qos(&t.offered_qos_profiles).unwrap_or_default(),
                        ),
                        type_description_hash: t.type_description_hash.clone(),
                    },
                    message_count: t.message_count,
                })
                .collect(),
            compression_format: self.compression.clone(),
            compression_mode: self.compression_mode.clone(),
            relative_file_paths: self.files.iter().map(|f| f.path.clone()).collect(),
            files: self
                .files
                .iter()
                .map(|f| FileInformation {
                    path: f.path.clone(),
                    starting_time: StartingTime {
                        nanoseconds_since_epoch: f.starting_time_ns,
                    },
                    duration: Duration {
                        nanoseconds: f.duration_ns,
                    },
                    message_count: f.message_count,
                })
                .collect(),
            custom_data: None,
            ros_distro: if self.ros_distro.is_empty() {
                "jazzy".into()
            } else {
                self.ros_distro.clone()
            },
        }
    }

    /// From the rosbag2 schema; checks the file list (at least one file, every path inside
    /// the bag directory).
    pub fn from_rosbag2(m: Rosbag2Metadata) -> Result<BagMetadata, MetadataError> {
        // rosbag2 reads `relative_file_paths`; `files` (version ≥ 5) adds per-file details.
        let mut files: Vec<FileInfo> = Vec::new();
        for p in &m.relative_file_paths {
            let detail = m.files.iter().find(|f| &f.path == p);
            files.push(FileInfo {
                path: p.clone(),
                starting_time_ns: detail.map_or(0, |f| f.starting_time.nanoseconds_since_epoch),
                duration_ns: detail.map_or(0, |f| f.duration.nanoseconds),
                message_count: detail.map_or(0, |f| f.message_count),
            });
        }
        if files.is_empty() {
            return Err(MetadataError::NoFiles);
        }
        if let Some(bad) = files.iter().find(|f| !confined(&f.path)) {
            return Err(MetadataError::OutsideBag(bad.path.clone()));
        }
        let topics = m
            .topics_with_message_count
            .into_iter()
            .map(|t| TopicMetadata {
                name: t.topic_metadata.name,
                type_name: t.topic_metadata.type_name,
                offered_qos_profiles: match t.topic_metadata.offered_qos_profiles {
                    OfferedQos::Profiles(p) => qos_to_yaml(&p),
                    OfferedQos::Serialized(s) => s,
                },
                type_description_hash: t.topic_metadata.type_description_hash,
                message_count: t.message_count,
            })
            .collect();
        Ok(BagMetadata {
            starting_time_ns: m.starting_time.nanoseconds_since_epoch,
            duration_ns: m.duration.nanoseconds,
            message_count: m.message_count,
            topics,
            compression: m.compression_format,
            compression_mode: m.compression_mode,
            files,
            version: m.version,
            ros_distro: m.ros_distro,
        })
    }

    /// The YAML body under `rosbag2_bagfile_information:` (also stored in the MCAP's
    /// `rosbag2` metadata record as `serialized_metadata`).
    pub fn to_yaml_body(&self) -> Result<String, MetadataError> {
        serde_saphyr::to_string(&self.to_rosbag2())
            .map_err(|e| MetadataError::Serialize(Box::new(e)))
    }

    /// The whole `metadata.yaml`.
    pub fn to_yaml(&self) -> Result<String, MetadataError> {
        serde_saphyr::to_string(&MetadataFile {
            rosbag2_bagfile_information: self.to_rosbag2(),
        })
        .map_err(|e| MetadataError::Serialize(Box::new(e)))
    }

    /// Parses a `metadata.yaml`; the error is one line.
    pub fn from_yaml(text: &str) -> std::result::Result<BagMetadata, MetadataError> {
        let f: MetadataFile =
            serde_saphyr::from_str(text).map_err(|e| MetadataError::Parse(Box::new(e)))?;
        BagMetadata::from_rosbag2(f.rosbag2_bagfile_information)
    }
}
