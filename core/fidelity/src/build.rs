//! Building an amortized explainer end to end: drive the actor on seeded random tracks, take
//! the exact Shapley values of the visited states as targets, train, and record the
//! provenance in the file's metadata. Deterministic: the same actor, background and settings
//! give the same file (exact values do not depend on the thread count; training is serial).

use crate::amortized::{AmortizedModel, TrainingSet};
use crate::collect;
use crate::train::TrainConfig;
use rlshap_nn::ActorModel;
use rlshap_shap::{BackgroundSet, ExactExplainer, Explainer};

/// Where the training states come from.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildSpec {
    /// The simulator's random tracks: environment seed and episodes.
    pub tracks_seed: u64,
    pub tracks: u32,
    /// [`collect::wide_track`]s (limits up to 130 km/h): seed and episodes.
    pub wide_seed: u64,
    pub wide: u32,
    /// Every how many steps a state is kept.
    pub every: usize,
    pub train: TrainConfig,
    /// Ensemble members (seeds `train.seed`, `+1`, …).
    pub members: usize,
    /// Exact fallback above this disagreement of the members.
    pub disagreement_max: Option<f64>,
    /// Training targets against a K-centroid k-means summary of the background (seed 0)
    /// instead of the background itself: far cheaper for a large background (the paper
    /// actor's 844 rows); the explainer still projects onto the full background's base value.
    pub target_kmeans: Option<usize>,
}

impl Default for BuildSpec {
    fn default() -> Self {
        BuildSpec {
            tracks_seed: 100,
            tracks: 20,
            wide_seed: 200,
            wide: 20,
            every: 3,
            train: TrainConfig::default(),
            members: 2,
            disagreement_max: None,
            target_kmeans: None,
        }
    }
}

impl BuildSpec {
    pub fn describe(&self) -> String {
        format!(
            "states of {} random tracks (environment seed {}) and {} wide tracks (seed {}), every {} steps",
            self.tracks, self.tracks_seed, self.wide, self.wide_seed, self.every
        )
    }
}

/// The training states of `spec` (normalized, row-major).
pub fn training_states(model: &ActorModel, spec: &BuildSpec) -> Result<Vec<f64>, String> {
    let mut raw = collect::random_tracks(model, spec.tracks_seed, spec.tracks, spec.every)?;
    raw.extend(collect::wide_tracks(
        model,
        spec.wide_seed,
        spec.wide,
        spec.every,
    )?);
    Ok(normalize(model, &raw))
}

/// Min-max normalizes raw rows as the actor does.
pub fn normalize(model: &ActorModel, raw: &[f64]) -> Vec<f64> {
    let m = model.n_inputs();
    let mut out = vec![0.0; raw.len()];
    for (o, r) in out.chunks_exact_mut(m).zip(raw.chunks_exact(m)) {
        model.normalize(r, o);
    }
    out
}

/// Exact values (f32 network, one state per rayon worker) of normalized `states`.
pub fn exact_values(
    model: &ActorModel,
    bg: &BackgroundSet,
    states: &[f64],
) -> Result<Vec<rlshap_shap::Explanation>, String> {
    let e = ExactExplainer::new(&model.actor, bg).map_err(|e| e.to_string())?;
    e.explain_many(states, true).map_err(|e| e.to_string())
}

/// Builds the amortized model of `model` against `bg` (`bg_source` describes it for the
/// provenance). `progress` gets messages.
pub fn build(
    model: &ActorModel,
    bg: &BackgroundSet,
    bg_source: &str,
    spec: &BuildSpec,
    progress: &mut dyn FnMut(&str),
) -> Result<AmortizedModel, String> {
    let states = training_states(model, spec)?;
    let n = states.len() / model.n_inputs();
    let target_bg = match spec.target_kmeans {
        Some(k) => bg
            .kmeans(k, true, 0)
            .map_err(|e| format!("--target-kmeans {k}: {e}"))?,
        None => bg.clone(),
    };
    progress(&format!(
        "{n} training states; exact values (K = {})",
        target_bg.len()
    ));
    let exact = exact_values(model, &target_bg, &states)?;
    let data = TrainingSet { states, exact };
    progress(&format!("training: {}", spec.train.describe()));
    let (mut am, rep) = AmortizedModel::train(
        model,
        bg,
        &data,
        &spec.train,
        spec.members,
        &mut |member, epoch, rmse| {
            if epoch % 50 == 0 || epoch + 1 == spec.train.epochs {
                progress(&format!("member {member} epoch {epoch}: rmse {rmse:.5}"));
            }
        },
    )?;
    am.disagreement_max = spec.disagreement_max;
    am.metadata
        .insert("train_states_source".into(), spec.describe());
    am.metadata.insert("background".into(), bg_source.into());
    am.metadata
        .insert("background_size".into(), bg.len().to_string());
    am.metadata.insert(
        "targets".into(),
        match spec.target_kmeans {
            None => "rlshap exact (interventional, all coalitions) against the background, f32 network".into(),
            Some(k) => format!(
                "rlshap exact (interventional, all coalitions) against a {k}-centroid k-means summary of the background (seed 0), f32 network"
            ),
        },
    );
    am.metadata
        .insert("members".into(), spec.members.to_string());
    am.metadata
        .insert("rlshap_version".into(), env!("CARGO_PKG_VERSION").into());
    am.metadata
        .insert("final_rmse".into(), format!("{:.6}", rep.final_rmse));
    Ok(am)
}
