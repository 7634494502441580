//! Helpers shared by the CLI's integration tests: run the `rlshap` binary, read its errors,
//! find repository files.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `rlshap` binary built for these tests.
pub fn rlshap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlshap"))
        .args(args)
        .output()
        .unwrap()
}

/// Runs the `rlshap` binary in `cwd`.
pub fn rlshap_in(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rlshap"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A path in the repository (`models/…`, `core/sim/tests/data/…`).
pub fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}
