//! `metadata.yaml` of a rosbag2 bag (version 9, Jazzy).

use serde::{Deserialize, Serialize};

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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileInfo {
    pub path: String,
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BagMetadata {
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
    pub topics: Vec<TopicMetadata>,
    pub compression: String,
    pub files: Vec<FileInfo>,
}

fn indent(text: &str, by: usize) -> String {
    let pad = " ".repeat(by);
    text.lines()
        .map(|l| format!("{pad}{l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

impl BagMetadata {
    /// The YAML body under `rosbag2_bagfile_information:` (also stored in the MCAP's
    /// `rosbag2` metadata record as `serialized_metadata`).
    pub fn to_yaml_body(&self) -> String {
        let mut s = String::new();
        s += "version: 9\nstorage_identifier: mcap\n";
        s += &format!("duration:\n  nanoseconds: {}\n", self.duration_ns);
        s += &format!(
            "starting_time:\n  nanoseconds_since_epoch: {}\n",
            self.starting_time_ns
        );
        s += &format!("message_count: {}\n", self.message_count);
        s += "topics_with_message_count:\n";
        for t in &self.topics {
            s += &format!(
                "  - topic_metadata:\n      name: {}\n      type: {}\n      serialization_format: cdr\n      offered_qos_profiles:\n{}\n      type_description_hash: {}\n    message_count: {}\n",
                t.name,
                t.type_name,
                indent(&t.offered_qos_profiles, 8),
                t.type_description_hash,
                t.message_count
            );
        }
        s += &format!("compression_format: \"{}\"\n", self.compression);
        s += &format!(
            "compression_mode: \"{}\"\n",
            if self.compression.is_empty() {
                ""
            } else {
                "MESSAGE"
            }
        );
        s += "relative_file_paths:\n";
        for f in &self.files {
            s += &format!("  - {}\n", f.path);
        }
        s += "files:\n";
        for f in &self.files {
            s += &format!(
                "  - path: {}\n    starting_time:\n      nanoseconds_since_epoch: {}\n    duration:\n      nanoseconds: {}\n    message_count: {}\n",
                f.path, f.starting_time_ns, f.duration_ns, f.message_count
            );
        }
        s += "custom_data: ~\nros_distro: jazzy\n";
        s
    }

    /// The whole `metadata.yaml`.
    pub fn to_yaml(&self) -> String {
        format!(
            "rosbag2_bagfile_information:\n{}",
            indent(&self.to_yaml_body(), 2)
        ) + "\n"
    }

    /// Parses a `metadata.yaml` (the fields this crate writes).
    pub fn from_yaml(text: &str) -> std::result::Result<BagMetadata, String> {
        let v: serde_yaml::Value = serde_yaml::from_str(text).map_err(|e| e.to_string())?;
        let info = v
            .get("rosbag2_bagfile_information")
            .ok_or("no 'rosbag2_bagfile_information' key")?;
        let u = |v: Option<&serde_yaml::Value>| v.and_then(serde_yaml::Value::as_u64).unwrap_or(0);
        let s = |v: Option<&serde_yaml::Value>| {
            v.and_then(serde_yaml::Value::as_str)
                .unwrap_or("")
                .to_string()
        };
        let mut topics = Vec::new();
        for t in info
            .get("topics_with_message_count")
            .and_then(|t| t.as_sequence())
            .into_iter()
            .flatten()
        {
            let m = t
                .get("topic_metadata")
                .ok_or("topic entry without topic_metadata")?;
            topics.push(TopicMetadata {
                name: s(m.get("name")),
                type_name: s(m.get("type")),
                offered_qos_profiles: m
                    .get("offered_qos_profiles")
                    .map(|q| serde_yaml::to_string(q).unwrap_or_default())
                    .unwrap_or_default(),
                type_description_hash: s(m.get("type_description_hash")),
                message_count: u(t.get("message_count")),
            });
        }
        let files = info
            .get("files")
            .and_then(|f| f.as_sequence())
            .into_iter()
            .flatten()
            .map(|f| FileInfo {
                path: s(f.get("path")),
                starting_time_ns: u(f
                    .get("starting_time")
                    .and_then(|t| t.get("nanoseconds_since_epoch"))),
                duration_ns: u(f.get("duration").and_then(|t| t.get("nanoseconds"))),
                message_count: u(f.get("message_count")),
            })
            .collect();
        Ok(BagMetadata {
            starting_time_ns: u(info
                .get("starting_time")
                .and_then(|t| t.get("nanoseconds_since_epoch"))),
            duration_ns: u(info.get("duration").and_then(|t| t.get("nanoseconds"))),
            message_count: u(info.get("message_count")),
            topics,
            compression: s(info.get("compression_format")),
            files,
        })
    }
}
