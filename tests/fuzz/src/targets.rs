//! The readers under test, each behind a function that takes one input, catches panics and
//! reports what happened. Accepted results are checked: a reader that accepts an input must
//! give finite values within the sanity ranges it documents.

use crate::Rng;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What one input did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Accepted,
    /// A clean error (the reader's message).
    Rejected(String),
    /// A panic (the bug this harness hunts), or an accepted result that breaks an invariant.
    Crash(String),
}

/// Counts over a run.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    pub inputs: u64,
    pub accepted: u64,
    pub rejected: u64,
    /// `(mutant id, mutation, message)` of every crash.
    pub crashes: Vec<(u64, String, String)>,
    /// The slowest input and its time.
    pub slowest: (u64, Duration),
}

impl Tally {
    pub fn add(&mut self, id: u64, mutation: &str, outcome: Outcome, took: Duration) {
        self.inputs += 1;
        if took > self.slowest.1 {
            self.slowest = (id, took);
        }
        match outcome {
            Outcome::Accepted => self.accepted += 1,
            Outcome::Rejected(_) => self.rejected += 1,
            Outcome::Crash(m) => self.crashes.push((id, mutation.to_string(), m)),
        }
    }

    pub fn summary(&self, kind: &str) -> String {
        format!(
            "{kind}: {} inputs, {} accepted, {} rejected cleanly, {} crashes; slowest #{} {:.1} ms",
            self.inputs,
            self.accepted,
            self.rejected,
            self.crashes.len(),
            self.slowest.0,
            self.slowest.1.as_secs_f64() * 1e3
        )
    }
}

fn guarded(f: impl FnOnce() -> Outcome) -> Outcome {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(o) => o,
        Err(p) => Outcome::Crash(format!(
            "panic: {}",
            p.downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default()
        )),
    }
}

/// Silences the default panic output while a run catches panics (restored by the guard).
pub struct QuietPanics(Option<PanicHook>);

type PanicHook = Box<dyn Fn(&std::panic::PanicHookInfo<'_>) + Sync + Send>;

impl QuietPanics {
    pub fn new() -> QuietPanics {
        let old = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        QuietPanics(Some(old))
    }
}

impl Default for QuietPanics {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for QuietPanics {
    fn drop(&mut self) {
        if let Some(old) = self.0.take() {
            if !std::thread::panicking() {
                std::panic::set_hook(old);
            }
        }
    }
}

/// A bag input: a bare `.mcap`, or a bag directory (`metadata.yaml` + the file).
pub fn bag_readers(path: &Path, scratch: &Path) -> Outcome {
    guarded(|| {
        let bag = match rlshap_bag::Bag::open(path) {
            Ok(b) => b,
            Err(e) => return Outcome::Rejected(e.to_string()),
        };
        let mut errors = Vec::new();
        // info
        if let Err(e) = bag.summary() {
            errors.push(e.to_string());
        }
        // check
        match rlshap_bag::check(&bag) {
            Ok(r) => {
                if r.decoded > r.messages {
                    return Outcome::Crash("check decoded more messages than it read".into());
                }
                if r.decoded < r.messages {
                    errors.push(format!("{} messages do not decode", r.messages - r.decoded));
                }
            }
            Err(e) => errors.push(e.to_string()),
        }
        // recover (of the first file)
        if let Some(f) = bag.files.first() {
            let out = scratch.join("recovered");
            let _ = std::fs::remove_dir_all(&out);
            match rlshap_bag::recover(f, &out) {
                Ok(r) => match rlshap_bag::Bag::open(&out).and_then(|b| b.messages()) {
                    Ok(back) if back.len() as u64 == r.recovered => {}
                    Ok(back) => {
                        return Outcome::Crash(format!(
                            "recover reported {} messages, the recovered bag holds {}",
                            r.recovered,
                            back.len()
                        ))
                    }
                    Err(e) => {
                        return Outcome::Crash(format!("the recovered bag does not read: {e}"))
                    }
                },
                Err(e) => errors.push(e.to_string()),
            }
        }
        if errors.iter().any(|e| e.contains('\n')) {
            return Outcome::Crash(format!("multi-line error: {errors:?}"));
        }
        if errors.is_empty() {
            Outcome::Accepted
        } else {
            Outcome::Rejected(errors.join("; "))
        }
    })
}

/// Writes mutant `id` of `seed` (an MCAP file with the `metadata.yaml` of its bag) under
/// `root`. One mutant in four is a bag directory with an edited `metadata.yaml`, one in four a
/// bag directory with the original one, the rest a bare `.mcap`. Returns the path to open and
/// the mutations applied.
pub fn write_bag_mutant(
    root: &Path,
    seed_mcap: &[u8],
    seed_yaml: &str,
    seed_file_name: &str,
    id: u64,
) -> std::io::Result<(PathBuf, String)> {
    let mut rng = Rng::new(id);
    let mut bytes = seed_mcap.to_vec();
    let mut names = Vec::new();
    // Mostly one mutation (deep paths stay reachable), sometimes two or three.
    let n = if rng.chance(60) { 1 } else { 2 + rng.below(2) };
    for _ in 0..n {
        names.push(crate::mcap::mutate_mcap(&mut bytes, &mut rng));
    }
    let dir = root.join("mutant");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let mode = rng.below(4);
    if mode >= 2 {
        let file = dir.join("mutant.mcap");
        std::fs::write(&file, &bytes)?;
        return Ok((file, names.join(" + ")));
    }
    std::fs::write(dir.join(seed_file_name), &bytes)?;
    let yaml = if mode == 0 {
        let (y, what) = crate::mcap::mutate_metadata(seed_yaml, seed_file_name, &mut rng);
        names.push(what);
        y
    } else {
        seed_yaml.to_string()
    };
    std::fs::write(dir.join("metadata.yaml"), yaml)?;
    Ok((dir, names.join(" + ")))
}

/// The states-CSV reader with the shipped actor's inputs: accepted rows must be finite and
/// representable in f32 (the actor's precision).
pub fn states_csv(text: &str, cols: &[rlshap_shap::states::FeatureColumn]) -> Outcome {
    guarded(|| match rlshap_shap::states::parse_states_csv(text, cols) {
        Ok(t) => {
            for i in 0..t.len() {
                if let Some(v) = t
                    .row(i)
                    .iter()
                    .find(|v| !v.is_finite() || v.abs() > f64::from(f32::MAX))
                {
                    return Outcome::Crash(format!("accepted row {i} with {v}"));
                }
            }
            Outcome::Accepted
        }
        Err(e) => Outcome::Rejected(e.to_string()),
    })
}

/// The track JSON reader: accepted tracks have finite limits within the stated range.
pub fn track_json(text: &str) -> Outcome {
    guarded(|| match rlshap_sim::Track::from_json_str(text) {
        Ok(t) => {
            for &l in t.limits_m_s() {
                if !(l.is_finite()
                    && (rlshap_sim::track::MIN_LIMIT_M_S..=rlshap_sim::track::MAX_LIMIT_M_S)
                        .contains(&l))
                {
                    return Outcome::Crash(format!("accepted a track with limit {l} m/s"));
                }
            }
            Outcome::Accepted
        }
        Err(e) => Outcome::Rejected(e.to_string()),
    })
}

/// The launch-file reader (its public `parse`).
pub fn launch_yaml(text: &str) -> Outcome {
    guarded(|| match rlshap_launch::parse(text, &[]) {
        Ok(_) => Outcome::Accepted,
        Err(e) => Outcome::Rejected(e.to_string()),
    })
}

/// The actor model file reader: accepted models act finitely on inputs within their bounds.
pub fn model_file(bytes: &[u8]) -> Outcome {
    guarded(|| match rlshap_nn::ActorModel::from_bytes(bytes) {
        Ok(m) => {
            for (lo, hi) in m.input_min.iter().zip(&m.input_max) {
                if lo.abs() > rlshap_nn::model::MAX_BOUND
                    || hi.abs() > rlshap_nn::model::MAX_BOUND
                    || hi - lo < rlshap_nn::model::MIN_SPAN
                {
                    return Outcome::Crash(format!("accepted model bounds [{lo}, {hi}]"));
                }
            }
            for k in 0..3 {
                let x: Vec<f64> = m
                    .input_min
                    .iter()
                    .zip(&m.input_max)
                    .map(|(lo, hi)| lo + (hi - lo) * f64::from(k) / 2.0)
                    .collect();
                let a = m.act(&x);
                if !a.is_finite() {
                    return Outcome::Crash(format!("accepted model acts {a} at {x:?}"));
                }
            }
            Outcome::Accepted
        }
        Err(e) => Outcome::Rejected(e.to_string()),
    })
}

/// Runs `f` and returns its outcome and time.
pub fn timed(f: impl FnOnce() -> Outcome) -> (Outcome, Duration) {
    let t = Instant::now();
    let o = f();
    (o, t.elapsed())
}
