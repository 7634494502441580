//! `rlshap amortize`: builds the amortized explainer of an actor (a small network trained on
//! exact Shapley values of the states the actor visits on seeded random tracks) and writes
//! its file beside the actor, then checks it against exact values on held-out tracks.

use crate::error::input;
use anyhow::Result;
use clap::Args;
use rlshap_fidelity::build::{build, exact_values, normalize, BuildSpec};
use rlshap_fidelity::{collect, compare, AmortizedExplainer, TrainConfig};
use rlshap_nn::ActorModel;
use rlshap_shap::Explainer;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct AmortizeArgs {
    /// Actor model file (safetensors).
    #[arg(long, value_name = "MODEL")]
    pub model: PathBuf,
    /// Background states CSV (raw values) [default: the model's stored background]; the file
    /// is only valid for this background.
    #[arg(long, value_name = "FILE.csv")]
    pub background: Option<PathBuf>,
    /// Output file [default: beside the model, `<model stem>.amortized.safetensors`].
    #[arg(long, short, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Seed of the network's initialization and mini-batch order.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Training states: random tracks of the simulator (environment seed).
    #[arg(long, default_value_t = 100)]
    pub tracks_seed: u64,
    /// Training states: how many random tracks.
    #[arg(long, default_value_t = 20)]
    pub tracks: u32,
    /// Training states: wide tracks (limits up to 130 km/h), seed.
    #[arg(long, default_value_t = 200)]
    pub wide_seed: u64,
    /// Training states: how many wide tracks.
    #[arg(long, default_value_t = 20)]
    pub wide: u32,
    /// Keep every N-th step of each training episode.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..))]
    pub every: u64,
    /// Training epochs.
    #[arg(long, default_value_t = TrainConfig::default().epochs as u64, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub epochs: u64,
    /// Hidden layer widths, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "128,128")]
    pub hidden: Vec<usize>,
    /// Training targets against a K-centroid k-means summary of the background (cheaper for
    /// large backgrounds); the held-out check still compares with exact values against the
    /// full background.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    pub target_kmeans: Option<u64>,
    /// Ensemble members (seeds --seed, --seed + 1, …); the explanation is their mean.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=16))]
    pub members: u64,
    /// Held-out check after training: random tracks of this environment seed (must differ
    /// from --tracks-seed) ...
    #[arg(long, default_value_t = 7)]
    pub check_seed: u64,
    /// ... this many (0: no check) ...
    #[arg(long, default_value_t = 20)]
    pub check_tracks: u32,
    /// ... every N-th step.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub check_every: u64,
    /// Worker threads for the exact values [default: one per core].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub threads: Option<u64>,
}

pub fn run(a: AmortizeArgs) -> Result<()> {
    if a.check_tracks > 0 && a.check_seed == a.tracks_seed {
        return Err(input(format!(
            "--check-seed {} is also --tracks-seed: the check must use tracks not trained on",
            a.check_seed
        )));
    }
    if a.hidden.is_empty() || a.hidden.iter().any(|&h| h == 0 || h > 4096) {
        return Err(input("--hidden: widths must be within 1..=4096"));
    }
    let model = ActorModel::load(&a.model).map_err(input)?;
    let bg = rlshap_node::explain::background(&model, a.background.as_deref())
        .map_err(|e| input(format!("{}: {e:#}", a.model.display())))?;
    let bg_source = match &a.background {
        Some(p) => p.display().to_string(),
        None => "the model file's stored background".into(),
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| rlshap_fidelity::amortized_path(&a.model));
    let spec = BuildSpec {
        tracks_seed: a.tracks_seed,
        tracks: a.tracks,
        wide_seed: a.wide_seed,
        wide: a.wide,
        every: a.every as usize,
        train: TrainConfig {
            hidden: a.hidden.clone(),
            epochs: a.epochs as usize,
            seed: a.seed,
            ..TrainConfig::default()
        },
        members: a.members as usize,
        disagreement_max: None,
        target_kmeans: a.target_kmeans.map(|k| k as usize),
    };
    let threads = a.threads.map(|t| t as usize);
    let start = Instant::now();
    let mut am = rlshap_shap::with_threads(threads, || {
        build(&model, &bg, &bg_source, &spec, &mut |msg| {
            eprintln!("{msg}")
        })
    })
    .map_err(input)?
    .map_err(|e| input(format!("{}: {e}", a.model.display())))?;
    eprintln!("built in {:.1} s", start.elapsed().as_secs_f64());
    am.metadata
        .insert("actor".into(), a.model.display().to_string());
    am.metadata.insert(
        "command".into(),
        std::env::args().collect::<Vec<_>>().join(" "),
    );
    if a.check_tracks > 0 {
        let raw =
            collect::random_tracks(&model, a.check_seed, a.check_tracks, a.check_every as usize)
                .map_err(input)?;
        let xs = normalize(&model, &raw);
        let exact = rlshap_shap::with_threads(threads, || exact_values(&model, &bg, &xs))
            .map_err(input)?
            .map_err(input)?;
        let ex = AmortizedExplainer::new(&model.actor, &model.model_id(), &bg, am.clone(), true)
            .map_err(input)?;
        let t = Instant::now();
        let got = rlshap_shap::with_threads(Some(1), || ex.explain_many(&xs, false))
            .map_err(input)?
            .map_err(input)?;
        let ms = t.elapsed().as_secs_f64() * 1e3 / got.len().max(1) as f64;
        let f = compare(&model.feature_names, &exact, &got, 3).map_err(input)?;
        eprint!("{}", f.to_text("amortized", "exact"));
        let (_, fallbacks) = ex.counts();
        eprintln!(
            "held-out check: {} states of {} tracks (seed {}), {ms:.3} ms/state on one thread, {fallbacks} exact fallbacks",
            got.len(),
            a.check_tracks,
            a.check_seed
        );
        am.metadata.insert(
            "check".into(),
            format!(
                "{} states of {} random tracks (environment seed {}, every {} steps): mean |Δφ| {:.4}, max {:.4}, max |residual| {:.1e}, {} exact fallbacks",
                got.len(),
                a.check_tracks,
                a.check_seed,
                a.check_every,
                f.mean_abs_diff,
                f.max_abs_diff,
                f.max_residual,
                fallbacks
            ),
        );
    }
    am.save(&out)
        .map_err(|e| input(format!("{}: {e}", out.display())))?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
