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

use std::path::PathBuf;

pub mod mcap_read;
pub mod metadata;
mod qos;
mod read;
mod write;

pub use metadata::{BagMetadata, FileInfo, MetadataError, TopicMetadata};
pub use qos::offered_qos_yaml;
pub use read::{
    check, recover, rewrite, Bag, BagMessage, BagSummary, CheckReport, MessageRef, RecoverReport,
    TopicInfo,
};
pub use write::{BagOptions, BagWriter, Compression, TopicSpec};

/// Errors of bag reading and writing; each names the file involved.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a bag: {problem}", path.display())]
    NotABag {
        path: PathBuf,
        #[source]
        problem: NotABag,
    },
    /// A damaged or truncated MCAP file.
    #[error("{}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: mcap_read::McapReadError,
    },
    #[error("{}: no summary section (was the writer killed? try `rlshap bag recover`)", path.display())]
    NoSummary { path: PathBuf },
    /// The MCAP writer failed.
    #[error("{}: {}", path.display(), describe_mcap(source))]
    Write {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("metadata: {0}")]
    Metadata(#[source] MetadataError),
    #[error("unknown topic '{0}' (add it before writing)")]
    UnknownTopic(String),
    #[error("{0}")]
    Invalid(String),
}

/// Why a path is not a bag.
#[derive(Debug, thiserror::Error)]
pub enum NotABag {
    #[error("no readable metadata.yaml ({0}); for a bag whose recorder was killed, run `rlshap bag recover` on its .mcap file")]
    NoMetadata(#[source] std::io::Error),
    #[error("metadata.yaml unreadable ({0})")]
    Unreadable(#[source] std::io::Error),
    #[error("metadata.yaml is larger than {} bytes", metadata::MAX_METADATA_BYTES)]
    TooLarge,
    #[error(transparent)]
    Metadata(#[from] MetadataError),
    #[error("file {file:?} resolves to {}, outside the bag directory", real.display())]
    Outside { file: String, real: PathBuf },
    #[error("not an MCAP file (bad magic)")]
    BadMagic,
}

pub type Result<T> = std::result::Result<T, BagError>;

pub(crate) fn io_err(path: &std::path::Path, source: std::io::Error) -> BagError {
    BagError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The mcap crate's I/O variant does not show its cause ("No space left on device" is the one
/// a user needs to see), so name it.
fn describe_mcap(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => format!("{e}: {io}"),
        other => other.to_string(),
    }
}
