//! Builds the configured SHAP explainer for an actor and its background.

use anyhow::{anyhow, bail, Result};
use rlshap_nn::model::ActorModel;
use rlshap_shap::{BackgroundSet, DeepExplainer, ExactExplainer, Explainer, KernelExplainer};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Exact interventional Shapley values over all coalitions.
    Exact,
    /// Kernel SHAP (sampled coalitions; exact when all fit the budget).
    Kernel,
    /// DeepSHAP (DeepLIFT rescale rule averaged over the background), as the paper used.
    Deep,
    /// Exact Shapley values against one reference state (the background mean).
    Baseline,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Exact => "exact",
            Method::Kernel => "kernel",
            Method::Deep => "deep",
            Method::Baseline => "baseline",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Precision {
    F32,
    F64,
}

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
                "the model {} stores no background set: pass a background CSV",
                model.model_id()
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

/// The explainer of the actor's action for `method`.
pub fn build(
    method: Method,
    model: &ActorModel,
    bg: &BackgroundSet,
    precision: Precision,
    kernel_samples: usize,
    parallel: bool,
) -> Result<Box<dyn Explainer + Send>> {
    fn boxed<T: rlshap_nn::Scalar>(
        method: Method,
        net: &rlshap_nn::Mlp<T>,
        bg: &BackgroundSet,
        samples: usize,
        parallel: bool,
    ) -> Result<Box<dyn Explainer + Send>, rlshap_shap::ShapError> {
        Ok(match method {
            Method::Exact => Box::new(ExactExplainer::new(net, bg)?.with_parallel(parallel)),
            Method::Baseline => {
                Box::new(ExactExplainer::baseline(net, &bg.mean())?.with_parallel(parallel))
            }
            Method::Kernel => {
                Box::new(KernelExplainer::new(net, bg, samples)?.with_parallel(parallel))
            }
            Method::Deep => Box::new(DeepExplainer::new(net, bg)?),
        })
    }
    let r = match precision {
        Precision::F32 => boxed(method, &model.actor, bg, kernel_samples, parallel),
        Precision::F64 => boxed(
            method,
            &model.actor.cast::<f64>(),
            bg,
            kernel_samples,
            parallel,
        ),
    };
    r.map_err(|e| anyhow!("{} explainer: {e}", method.name()))
}
