//! Crafted bags of every class that once crashed the bag tools (record lengths near
//! u64::MAX at top level and inside plain and zstd chunks, a short attachment, a lying
//! uncompressed size, a schema with a 4e9-element fixed array, a recursive schema, a summary
//! string length of 0xFFFFFFFF, a CDR string past its payload, a truncated chunk, a bad CRC,
//! metadata.yaml paths leaving the bag, a bag with no files), and every fuzz regression input,
//! through `rlshap bag check|info|recover`: never a panic or a signal; `check` exits 2 with one
//! line naming the file and the problem.
#![allow(clippy::unwrap_used)]

mod common;
use common::{repo, rlshap, stderr};
use std::os::unix::process::ExitStatusExt;

fn inputs() -> Vec<std::path::PathBuf> {
    let mut out: Vec<_> = std::fs::read_dir(repo("tests/regressions/bags"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir() || p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    out.sort();
    out
}

#[test]
fn crafted_and_regression_bags_give_one_line_errors_never_crashes() {
    let tmp = tempfile::tempdir().unwrap();
    let inputs = inputs();
    assert!(inputs.len() >= 14, "{inputs:?}");
    for p in inputs {
        let ps = p.display().to_string();
        let valid = p.file_name().is_some_and(|n| n == "valid");
        for cmd in ["check", "info"] {
            let o = rlshap(&["bag", cmd, &ps]);
            let code = o.status.code();
            assert!(
                o.status.signal().is_none() && code != Some(101),
                "bag {cmd} {ps}: {:?} {}",
                o.status,
                stderr(&o)
            );
            assert!(
                matches!(code, Some(0 | 2)),
                "bag {cmd} {ps}: {code:?} {}",
                stderr(&o)
            );
            if code == Some(2) {
                let err = stderr(&o);
                assert_eq!(err.lines().count(), 1, "bag {cmd} {ps}: {err}");
                assert!(
                    err.starts_with("error: ") && err.contains(&ps),
                    "bag {cmd} {ps}: {err}"
                );
            }
            if cmd == "check" {
                assert_eq!(
                    code,
                    Some(if valid { 0 } else { 2 }),
                    "bag check {ps}: {}",
                    stderr(&o)
                );
            }
        }
        if p.is_file() {
            let out = tmp.path().join(p.file_stem().unwrap());
            let o = rlshap(&["bag", "recover", &ps, "--out", &out.display().to_string()]);
            assert!(
                o.status.signal().is_none() && matches!(o.status.code(), Some(0 | 2)),
                "bag recover {ps}: {:?} {}",
                o.status,
                stderr(&o)
            );
            if o.status.success() {
                // Whatever was recovered is a valid bag (payloads are kept as they were: a
                // payload that did not decode still does not).
                let c = rlshap(&["bag", "info", &out.display().to_string()]);
                assert!(c.status.success(), "recovered {ps}: {}", stderr(&c));
            }
        }
    }
}
