//! `rlshap rollout`: one episode with a policy (a model or an actions file) on a chosen track,
//! written as a reference-format CSV.

use crate::error::input;
use crate::io::{read, write_atomic};
use anyhow::{Context, Result};
use clap::Args;
use rlshap_sim::{parse_actions, rollout, Env, EnvConfig, Preset, Track};
use std::path::PathBuf;

/// Where the track of an episode comes from.
#[derive(Debug, Args, Clone)]
#[group(required = false, multiple = false)]
pub struct TrackArgs {
    /// Track file in the reference `*_track.json` format. Sanity ranges: limits 1–250 km/h,
    /// signs from 0 m to 10,000 km, strictly increasing.
    #[arg(long, value_name = "FILE.json")]
    pub track: Option<PathBuf>,
    /// Random track drawn as the original StochasticTrack after `seed(N)`.
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Fixed layout: `original` (50/80/40/50 km/h) or `paper` (50/120/40/50 km/h) [default: paper].
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
}

#[derive(Debug, Args)]
pub struct RolloutArgs {
    #[command(flatten)]
    pub track: TrackArgs,
    /// With --seed: use the track of the K-th reset after seeding (0 = first).
    #[arg(long, value_name = "K", default_value_t = 0, requires = "seed")]
    pub episode: u32,
    #[command(flatten)]
    pub actions: ActionArgs,
    /// Output CSV (reference columns); written atomically. Default: standard output.
    #[arg(long, short, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
#[group(required = true, multiple = false)]
pub struct ActionArgs {
    /// File with one action per line (used in order; values outside [-1, 1] are clipped).
    #[arg(long, value_name = "FILE")]
    pub actions: Option<PathBuf>,
    /// The same action at every step until the episode ends.
    #[arg(long, value_name = "A", allow_negative_numbers = true)]
    pub constant: Option<f64>,
}

impl TrackArgs {
    /// Builds the environment (already seeded and advanced to the requested episode).
    pub fn env(&self, episode: u32, cfg: EnvConfig) -> Result<Env> {
        if let Some(path) = &self.track {
            let text = read(path)?;
            let track = Track::from_json_str(&text)
                .map_err(|e| input(format!("{}: {e}", path.display())))?;
            return Ok(Env::fixed(track, cfg));
        }
        if let Some(seed) = self.seed {
            let mut env = Env::random(seed, cfg);
            for _ in 0..episode {
                env.reset();
            }
            // The next reset (the rollout's) draws the track of episode K.
            return Ok(env);
        }
        let track = self.preset.unwrap_or_default().track().map_err(input)?;
        Ok(Env::fixed(track, cfg))
    }
}

pub fn run(a: RolloutArgs) -> Result<()> {
    // Read and check every input before writing anything.
    let mut env = a.track.env(a.episode, EnvConfig::default())?;
    let actions: Box<dyn Iterator<Item = f64>> = match (&a.actions.actions, a.actions.constant) {
        (Some(path), _) => {
            let text = read(path)?;
            let v = parse_actions(&text).map_err(|e| input(format!("{}: {e}", path.display())))?;
            Box::new(v.into_iter())
        }
        (None, Some(c)) if c.is_finite() => Box::new(std::iter::repeat(c)),
        (None, Some(c)) => return Err(input(format!("--constant {c}: the action must be finite"))),
        (None, None) => return Err(input("give --actions FILE or --constant A")),
    };
    let r = rollout(&mut env, actions);
    let mut csv = Vec::new();
    r.write_csv(&mut csv)?;
    // No output with NaN or infinity in it: name the input and the step instead.
    if let Some((row, col, v)) = crate::io::first_non_finite(&String::from_utf8_lossy(&csv)) {
        let source = match (&a.track.track, &a.actions.actions) {
            (Some(t), _) => t.display().to_string(),
            (None, Some(p)) => p.display().to_string(),
            _ => "the rollout".into(),
        };
        return Err(input(format!(
            "{source}: step row {row}: '{col}' is {v} (not finite); nothing written"
        )));
    }
    match &a.out {
        Some(path) => write_atomic(path, &csv)?,
        None => {
            use std::io::Write;
            std::io::stdout()
                .write_all(&csv)
                .context("writing to standard output")?;
        }
    }
    let last = r.steps.last();
    eprintln!(
        "{} steps, return {:.3}, energy {:.4} kWh, position {:.1} m, {}",
        r.steps.len(),
        r.total_return(),
        last.map_or(0.0, |s| s.info.energy_total_kwh),
        last.map_or(0.0, |s| s.info.position),
        match last {
            Some(s) if s.terminated => "route finished",
            Some(s) if s.truncated => "truncated at the step limit",
            _ => "actions ran out before the episode ended",
        }
    );
    Ok(())
}
