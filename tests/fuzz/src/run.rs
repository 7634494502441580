//! The in-process fuzz run: `n_bag` bag mutants and `n_other` mutants of each other input
//! kind through their readers, from `seed`. Used by the bounded test and `rlshap-fuzz run`.

use crate::targets::{self, timed, Outcome, QuietPanics, Tally};
use crate::{seeds, text, Rng};
use std::path::Path;

/// The tallies of one run, by input kind.
#[derive(Debug, Default)]
pub struct Report {
    pub kinds: Vec<(&'static str, Tally)>,
}

impl Report {
    pub fn crashes(&self) -> usize {
        self.kinds.iter().map(|(_, t)| t.crashes.len()).sum()
    }
}

/// Runs the mutants; each crashing input is written to `save` (if given) for a regression
/// file.
pub fn run(
    seed: u64,
    n_bag: u64,
    n_other: u64,
    small_bags: bool,
    scratch: &Path,
    save: Option<&Path>,
) -> anyhow::Result<Report> {
    let _quiet = QuietPanics::new();
    let mut report = Report::default();
    let keep = |kind: &str, id: u64, data: &[u8]| {
        if let Some(dir) = save {
            let _ = std::fs::create_dir_all(dir);
            let _ = std::fs::write(dir.join(format!("{kind}_{seed}_{id}")), data);
        }
    };

    let bag_seeds = seeds::bag_seeds(scratch, small_bags.then_some(150))?;
    let mut tally = Tally::default();
    for i in 0..n_bag {
        let s = &bag_seeds[(i % bag_seeds.len() as u64) as usize];
        let id = seed.wrapping_mul(1_000_003).wrapping_add(i);
        let (path, what) = targets::write_bag_mutant(scratch, &s.mcap, &s.yaml, &s.file_name, id)?;
        let (o, took) = timed(|| targets::bag_readers(&path, scratch));
        if matches!(o, Outcome::Crash(_)) {
            let bytes = if path.is_dir() {
                std::fs::read(path.join(&s.file_name)).unwrap_or_default()
            } else {
                std::fs::read(&path).unwrap_or_default()
            };
            keep(&format!("bag_{}", s.name), id, &bytes);
        }
        tally.add(id, &format!("{} {what}", s.name), o, took);
    }
    report.kinds.push(("bag", tally));

    let cols = seeds::state_columns()?;
    let states = seeds::states_seed()?;
    let tracks = seeds::track_seeds()?;
    let launches = seeds::launch_seeds()?;
    let model = seeds::model_seed()?;
    let mut t_states = Tally::default();
    let mut t_tracks = Tally::default();
    let mut t_launch = Tally::default();
    let mut t_model = Tally::default();
    for i in 0..n_other {
        let id = seed.wrapping_mul(1_000_003).wrapping_add(i);
        let mut rng = Rng::new(id);
        let (m, what) = text::mutate_text(&states, &mut rng);
        let (o, took) = timed(|| targets::states_csv(&m, &cols));
        if matches!(o, Outcome::Crash(_)) {
            keep("states", id, m.as_bytes());
        }
        t_states.add(id, &what, o, took);

        let (m, what) = text::mutate_text(&tracks[i as usize % tracks.len()], &mut rng);
        let (o, took) = timed(|| targets::track_json(&m));
        if matches!(o, Outcome::Crash(_)) {
            keep("track", id, m.as_bytes());
        }
        t_tracks.add(id, &what, o, took);

        let (m, what) = text::mutate_text(&launches[i as usize % launches.len()], &mut rng);
        let (o, took) = timed(|| targets::launch_yaml(&m));
        if matches!(o, Outcome::Crash(_)) {
            keep("launch", id, m.as_bytes());
        }
        t_launch.add(id, &what, o, took);

        let (m, what) = text::mutate_model(&model, &mut rng);
        let (o, took) = timed(|| targets::model_file(&m));
        if matches!(o, Outcome::Crash(_)) {
            keep("model", id, &m);
        }
        t_model.add(id, &what, o, took);
    }
    report.kinds.push(("states-csv", t_states));
    report.kinds.push(("track-json", t_tracks));
    report.kinds.push(("launch-yaml", t_launch));
    report.kinds.push(("model-file", t_model));
    Ok(report)
}
