//! rlshap's fuzz harness on stable Rust: seeded, structure-aware mutation of real inputs,
//! fed through the project's readers.
//!
//! - [`mcap`]: mutants of real MCAP bags: byte flips, truncations, huge length fields,
//!   duplicated and deleted records, chunk-header edits, and edits *inside* chunks (inner
//!   records, schemas, CDR payloads) that are re-compressed with a valid CRC so they reach the
//!   schema-driven decoder; plus `metadata.yaml` edits (path traversal, no files, garbage).
//! - [`text`]: mutants of states CSVs, track JSON, launch YAML and model files.
//! - [`targets`]: each input through its readers (`Bag::open`/summary/check/messages/recover,
//!   `parse_states_csv`, `Track::from_json_str`, `rlshap_launch::parse`,
//!   `ActorModel::from_bytes`), with panics caught and counted and the accepted results
//!   checked for finiteness.
//!
//! The same seed gives the same mutants. The bounded run is the `bounded` test; long runs and
//! the run through the real `rlshap` binaries are `rlshap-fuzz` subcommands (see its help).

pub mod mcap;
pub mod targets;
pub mod text;

/// SplitMix64: a tiny, stable, seedable generator (mutants must not change with a crate
/// version).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`0` for `n == 0`).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }

    pub fn chance(&mut self, percent: u64) -> bool {
        self.next_u64() % 100 < percent
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> Option<&'a T> {
        if items.is_empty() {
            None
        } else {
            items.get(self.below(items.len()))
        }
    }
}

/// The workspace root (for the seed files).
pub fn workspace_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap_or_else(|_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
}

/// Hostile numbers for text fields.
pub const HOSTILE_NUMBERS: [&str; 24] = [
    "1e39",
    "-1e39",
    "3.5e38",
    "1e308",
    "-1e308",
    "1.8e308",
    "5e-324",
    "1e-40",
    "-0",
    "0",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "Infinity",
    "18446744073709551616",
    "-9223372036854775809",
    "4294967296",
    "99999999999999999999999999",
    "0x10",
    "1e",
    "",
    "1..2",
    "٣",
];

pub mod run;
pub mod seeds;
