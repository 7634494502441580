//! Errors of the simulator crate: unusable tracks and actions files.

use thiserror::Error;

/// A track description that cannot be used.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TrackError {
    /// The text is not valid JSON or lacks a required key.
    #[error("line {line}: {message}")]
    Parse { line: usize, message: String },
    /// The JSON is well formed but describes an invalid track.
    #[error("{}{message}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    Invalid {
        line: Option<usize>,
        message: String,
    },
    /// An unknown preset name.
    #[error("unknown track preset '{0}' (known: original, paper)")]
    UnknownPreset(String),
}

/// A line of an actions file that is not a finite number.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("line {line}: {message}")]
pub struct ActionsError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong with it.
    pub message: String,
}

/// The tracks of a [`crate::TrackSource`] cannot be had.
#[derive(Debug, Error)]
pub enum TrackSourceError {
    #[error(transparent)]
    Preset(#[from] TrackError),
    #[error("{}: {source}", path.display())]
    File {
        path: std::path::PathBuf,
        #[source]
        source: TrackFileError,
    },
}

/// Why a track file cannot be used.
#[derive(Debug, Error)]
pub enum TrackFileError {
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Track(#[from] TrackError),
}

/// The power model's JSON does not describe the original's 2-10-10-10-1 network.
#[derive(Debug, Error)]
pub enum PowerModelError {
    #[error("{0}")]
    Json(#[source] serde_json::Error),
    #[error("power model layers must be 2x10, 10x10, 10x10, 10x1")]
    Shape,
}
