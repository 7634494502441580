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
    rlshap_nn::model::write_atomic(path, bytes).map_err(anyhow::Error::new)
}

/// The first value of a CSV (header line, then data rows) that is not a finite number:
/// `(data row starting at 1, column, text)`. Empty fields are not numbers and are skipped.
pub fn first_non_finite(csv: &str) -> Option<(usize, String, String)> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    for (row, line) in lines.enumerate() {
        for (k, field) in line.split(',').enumerate() {
            if let Ok(v) = field.trim().parse::<f64>() {
                if !v.is_finite() {
                    let col = header.get(k).copied().unwrap_or("?").to_string();
                    return Some((row + 1, col, field.to_string()));
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    #[test]
    fn finds_nan_and_inf_fields() {
        assert_eq!(super::first_non_finite("a,b\n1,2\n3,4\n"), None);
        assert_eq!(
            super::first_non_finite("a,b\n1,2\n3,NaN\n"),
            Some((2, "b".into(), "NaN".into()))
        );
        assert_eq!(
            super::first_non_finite("a,b\n-inf,2\n"),
            Some((1, "a".into(), "-inf".into()))
        );
    }
}
