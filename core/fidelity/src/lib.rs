//! Fidelity of fast SHAP explainers against exact Shapley values (issue #20).
//!
//! * [`compare`]: the fidelity table of one method against a reference on the same states and
//!   background — per-feature mean/max |Δφ|, rank and sign agreement, the worst states.
//! * [`collect`]: states an actor visits on random tracks (training and held-out sets).
//! * [`amortized`]: the amortized explainer — a small network trained on exact values,
//!   projected for additivity, exact outside its trust region — and its file.
//! * [`train`]: the seeded training of that network.

pub mod amortized;
pub mod build;
pub mod cancel;
pub mod collect;
pub mod compare;
pub mod train;

pub use amortized::{AmortizedExplainer, AmortizedModel, TrainingSet};
pub use compare::{compare, FeatureFidelity, Fidelity, WorstState};
pub use train::{TrainConfig, TrainReport};

use rlshap_nn::ActorModel;
use rlshap_shap::{BackgroundSet, Explainer, Precision};
use std::path::{Path, PathBuf};

/// The amortized explainer's file of an actor file: beside it, `<stem>.amortized.safetensors`.
pub fn amortized_path(model: &Path) -> PathBuf {
    let stem = model
        .file_stem()
        .map_or_else(|| "actor".into(), |s| s.to_string_lossy().to_string());
    model.with_file_name(format!("{stem}.amortized.safetensors"))
}

/// The amortized explainer of `model`'s actor from its trained file `am` (exact outside its
/// trust region). Every other method is built by `rlshap_onnx::build_explainer`.
pub fn build_amortized(
    model: &ActorModel,
    precision: Precision,
    bg: &BackgroundSet,
    am: &AmortizedModel,
) -> Result<Box<dyn Explainer + Send>, String> {
    let am = am.clone();
    let id = model.model_id();
    Ok(match precision {
        Precision::F32 => Box::new(AmortizedExplainer::new(&model.actor, &id, bg, am, true)?),
        Precision::F64 => Box::new(AmortizedExplainer::new(
            &model.actor.cast::<f64>(),
            &id,
            bg,
            am,
            true,
        )?),
    })
}
