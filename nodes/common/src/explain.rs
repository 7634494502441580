//! Builds the configured SHAP explainer for an actor and its background.

use anyhow::{anyhow, bail, Result};
use rlshap_nn::model::ActorModel;
use rlshap_shap::{BackgroundSet, Explainer, Options};
use std::path::Path;

pub use rlshap_shap::{Method, Precision};

/// The background in the actor's input space: the states of `csv` (raw values, a states or
/// rollout CSV) or else the model's stored background, min-max normalized like the actor's
/// input.
pub fn background(model: &ActorModel, csv: Option<&Path>) -> Result<BackgroundSet> {
    let (raw, weights): (Vec<f64>, Option<Vec<f64>>) = match csv {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
            let cols = feature_columns(&model.feature_names);
            let t = rlshap_shap::states::parse_states_csv(&text, &cols)
                .map_err(|e| anyhow!("{}: {e}", path.display()))?;
            (t.rows, t.weights)
        }
        None => match &model.background {
            Some(b) if !b.is_empty() => (b.states.clone(), b.weights.clone()),
            _ => bail!(
                "the model {} stores no background set: pass a background CSV{}",
                source(model),
                if model.onnx.is_some() {
                    " (or add 'rlshap.background_states' to the ONNX metadata or its sidecar)"
                } else {
                    ""
                }
            ),
        },
    };
    let m = model.n_inputs();
    let mut norm = vec![0.0; raw.len()];
    for (r, n) in raw.chunks_exact(m).zip(norm.chunks_exact_mut(m)) {
        model.normalize(r, n);
    }
    BackgroundSet::new(m, norm, weights).map_err(|e| anyhow!("background: {e}"))
}

/// How the model is named in messages: its ONNX file, or its id.
fn source(model: &ActorModel) -> String {
    match &model.onnx {
        Some(o) => o.file.display().to_string(),
        None => model.model_id(),
    }
}

/// CSV column names of the model inputs: the feature name, or the simulator's reference-CSV
/// spelling (`current_limit`, as in rollout CSVs).
pub fn feature_columns(names: &[String]) -> Vec<rlshap_shap::states::FeatureColumn> {
    names
        .iter()
        .map(|n| {
            let c = rlshap_shap::states::FeatureColumn::new(n);
            match rlshap_sim::Feature::from_name(n) {
                Some(f) => c.with_alias(f.csv_name()),
                None => c,
            }
        })
        .collect()
}

/// The explainer of the actor's action for `method` (Kernel SHAP with `kernel_samples`
/// coalitions, 0 = the default budget; `parallel` spreads one state's coalitions over the
/// rayon pool).
pub fn build(
    method: Method,
    model: &ActorModel,
    bg: &BackgroundSet,
    precision: Precision,
    kernel_samples: usize,
    parallel: bool,
) -> Result<Box<dyn Explainer + Send>> {
    let opts = Options {
        samples: (kernel_samples > 0).then_some(kernel_samples),
        seed: 0,
        parallel_coalitions: parallel,
    };
    rlshap_onnx::build_explainer(method, model, precision, bg, &opts)
        .map_err(|e| anyhow!("{} explainer of {}: {e}", method.name(), source(model)))
}
