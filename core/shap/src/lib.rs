//! Shapley-value explanations of a scalar function `f: R^M → R` — here the DDPG actor's action
//! after tanh — at a state `x` against a background set `B` (rows with optional weights).
//!
//! * [`ExactExplainer`]: interventional Shapley values over all `2^M` coalitions,
//!   `v(S) = E_b[f(x_S, b_rest)]`, exact Shapley weights; for networks the coalition rows are
//!   batched in cache-sized blocks with the first layer precomputed ([`MlpGame`]).
//! * [`KernelExplainer`]: Kernel SHAP (weighted least squares with the efficiency constraint,
//!   paired sampling); exact when every coalition fits the budget.
//! * [`DeepExplainer`]: DeepSHAP, the DeepLIFT rescale rule averaged over the background as
//!   shap's `DeepExplainer` computes it, for dense ReLU/tanh networks.
//! * baseline: Shapley values against one reference state ([`ExactExplainer::baseline`]).
//!
//! Every method reports the base value `φ0 = Σ_b w_b f(b)`, `f(x)` and `φ`, with
//! `φ0 + Σ φ_i = f(x)` (checked by [`Explanation::residual`]).

mod background;
mod deep;
mod error;
pub mod exact;
mod game;
pub mod kernel;
pub mod states;

pub use background::BackgroundSet;
pub use deep::{DeepExplainer, DeepScratch, RESCALE_EPS};
pub use error::ShapError;
pub use exact::{shapley_from_values, varying_features, ExactExplainer, MAX_EXACT_FEATURES};
pub use game::{check_mlp, FnModel, Game, MlpGame, Model, ModelGame, DEFAULT_BLOCK_ROWS};
pub use kernel::{default_samples, KernelExplainer};

use rayon::prelude::*;
use rlshap_nn::{Mlp, Scalar};

/// The explanation of one state.
#[derive(Debug, Clone, PartialEq)]
pub struct Explanation {
    /// `φ0 = Σ_b w_b f(b)`.
    pub base_value: f64,
    /// `f(x)`.
    pub fx: f64,
    /// One value per model input.
    pub phi: Vec<f64>,
}

impl Explanation {
    /// `φ0 + Σ φ_i − f(x)` (0 for an additive explanation).
    pub fn residual(&self) -> f64 {
        self.base_value + self.phi.iter().sum::<f64>() - self.fx
    }
}

/// One interface for every method.
pub trait Explainer: Sync {
    /// Number of model inputs M.
    fn n_features(&self) -> usize;
    /// `φ0`, the weighted mean of f over the background.
    fn base_value(&self) -> f64;
    /// Explains one state (`x.len() == M`, finite).
    fn explain(&self, x: &[f64]) -> Result<Explanation, ShapError>;
    /// Explains row-major states `[N, M]`, spread over the rayon pool when `parallel`.
    fn explain_many(&self, states: &[f64], parallel: bool) -> Result<Vec<Explanation>, ShapError> {
        let m = self.n_features();
        check_states_len(states, m)?;
        if parallel {
            states
                .par_chunks_exact(m)
                .map(|x| self.explain(x))
                .collect()
        } else {
            states.chunks_exact(m).map(|x| self.explain(x)).collect()
        }
    }
}

/// Checks that row-major `states` hold whole rows of `m` values.
pub(crate) fn check_states_len(states: &[f64], m: usize) -> Result<(), ShapError> {
    if m == 0 || states.len() % m != 0 {
        return Err(ShapError::RaggedStates {
            len: states.len(),
            n_features: m,
        });
    }
    Ok(())
}

/// Runs `f` on a rayon pool of `threads` workers (`None` or 0: one per core), so that the
/// parallel paths ([`Explainer::explain_many`], parallel coalitions) use exactly that many.
pub fn with_threads<R: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> R + Send,
) -> Result<R, ShapError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| ShapError::ThreadPool(e.to_string()))?;
    Ok(pool.install(f))
}

/// The number of workers of the current rayon pool.
pub fn current_threads() -> usize {
    rayon::current_num_threads()
}

/// The explanation methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Method {
    /// Exact interventional Shapley values over all coalitions.
    Exact,
    /// Kernel SHAP (sampled coalitions; exact when all fit the budget).
    Kernel,
    /// DeepSHAP (DeepLIFT rescale rule averaged over the background), as the paper used.
    Deep,
    /// Exact Shapley values against one reference state (the background mean).
    Baseline,
    /// A small network trained on exact values of the states the actor visits, projected for
    /// additivity, exact outside its training range (`rlshap-fidelity`; needs its trained file).
    Amortized,
}

/// Arithmetic precision of the network evaluations of an explainer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Precision {
    /// The actor's own precision.
    #[default]
    F32,
    /// Double precision (the actor's weights widened; additivity to ~1e-15).
    F64,
}

impl Method {
    /// The methods [`build_explainer`] builds from a network and a background alone
    /// ([`Method::Amortized`] also needs its trained file).
    pub const ALL: [Method; 4] = [
        Method::Exact,
        Method::Kernel,
        Method::Deep,
        Method::Baseline,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Exact => "exact",
            Method::Kernel => "kernel",
            Method::Deep => "deep",
            Method::Baseline => "baseline",
            Method::Amortized => "amortized",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = ShapError;
    fn from_str(s: &str) -> Result<Self, ShapError> {
        Method::ALL
            .into_iter()
            .chain([Method::Amortized])
            .find(|m| m.name() == s)
            .ok_or_else(|| ShapError::UnknownMethod(s.to_string()))
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings of [`build_explainer`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Options {
    /// Kernel SHAP coalition budget; `None` = [`default_samples`].
    pub samples: Option<usize>,
    /// Kernel SHAP sampling seed.
    pub seed: u64,
    /// Spread the coalitions of one state over the rayon pool (exact, kernel, baseline).
    pub parallel_coalitions: bool,
}

/// An explainer of `net` (one output) for `method`. `baseline` explains against one reference
/// state: the background's weighted mean (a one-row background is that row).
pub fn build_explainer<T: Scalar>(
    method: Method,
    net: &Mlp<T>,
    bg: &BackgroundSet,
    opts: &Options,
) -> Result<Box<dyn Explainer + Send>, ShapError> {
    Ok(match method {
        Method::Exact => {
            Box::new(ExactExplainer::new(net, bg)?.with_parallel(opts.parallel_coalitions))
        }
        Method::Baseline => Box::new(
            ExactExplainer::baseline(net, &bg.mean())?.with_parallel(opts.parallel_coalitions),
        ),
        Method::Kernel => {
            let samples = opts.samples.unwrap_or(default_samples(net.n_inputs()));
            Box::new(
                KernelExplainer::new(net, bg, samples)?
                    .with_seed(opts.seed)
                    .with_parallel(opts.parallel_coalitions),
            )
        }
        Method::Deep => Box::new(DeepExplainer::new(net, bg)?),
        Method::Amortized => return Err(ShapError::NeedsTrainedModel(method.name())),
    })
}

/// [`build_explainer`] for an f32 actor, evaluated in `precision`.
pub fn build_actor_explainer(
    method: Method,
    actor: &Mlp<f32>,
    precision: Precision,
    bg: &BackgroundSet,
    opts: &Options,
) -> Result<Box<dyn Explainer + Send>, ShapError> {
    match precision {
        Precision::F32 => build_explainer(method, actor, bg, opts),
        Precision::F64 => build_explainer(method, &actor.cast::<f64>(), bg, opts),
    }
}
