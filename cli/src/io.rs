//! File helpers shared by the subcommands.

use crate::error::input;
use anyhow::Result;
use std::path::Path;

/// Reads a text file; a missing or unreadable file is an input error naming the path.
pub fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| input(format!("{}: {e}", path.display())))
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder, then rename), so a
/// failed run never leaves a partial file behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    rlshap_nn::model::write_atomic(path, bytes).map_err(anyhow::Error::msg)
}
