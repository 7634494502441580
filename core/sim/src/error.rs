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
