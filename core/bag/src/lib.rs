//! rosbag2 (ROS 2 Jazzy) bags without ROS: a bag directory with `metadata.yaml` (version 9)
//! and MCAP files (profile `ros2`, `ros2msg` schemas with dependency sections, `cdr` payloads,
//! `offered_qos_profiles` and `topic_type_hash` channel metadata, chunked with indexes and
//! statistics).
//!
//! - [`BagWriter`]: records messages (split by size or duration, compression none/zstd/lz4);
//!   `finish()` must be called and its errors handled.
//! - [`Bag`]: opens a bag directory or a bare `.mcap` file; messages, per-topic counts, times.
//! - [`recover`]: rebuilds a valid bag from a file whose writer was killed, keeping every
//!   message of every complete chunk.
//! - [`check`]: decodes every message against the schema stored with it.
//!
//! Reading never trusts the files: [`mcap_read`] checks every length against the bytes left
//! and bounds every allocation; `metadata.yaml` paths must stay inside the bag directory.

pub mod mcap_read;
pub mod metadata;
mod qos;
mod read;
mod write;

pub use metadata::{BagMetadata, FileInfo, TopicMetadata};
pub use qos::offered_qos_yaml;
pub use read::{
    check, recover, rewrite, Bag, BagMessage, BagSummary, CheckReport, MessageRef, RecoverReport,
    TopicInfo,
};
pub use write::{BagOptions, BagWriter, Compression, TopicSpec};

/// Errors of bag reading and writing; each names the file involved.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("{path}: not a bag: {message}")]
    NotABag { path: String, message: String },
    #[error("{path}: {message}")]
    Mcap { path: String, message: String },
    #[error("unknown topic '{0}' (add it before writing)")]
    UnknownTopic(String),
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, BagError>;

pub(crate) fn io_err(path: &std::path::Path, e: impl std::fmt::Display) -> BagError {
    BagError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}
