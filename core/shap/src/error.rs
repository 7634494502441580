//! [`ShapError`], the explainers' one error type.

use thiserror::Error;

/// Everything that can go wrong when building an explainer or explaining a state. All of it is
/// caused by the caller's input (shapes, values, settings); nothing here is a bug.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ShapError {
    #[error("the background set is empty")]
    EmptyBackground,
    #[error("a background with {0} features: at least one is needed")]
    NoFeatures(usize),
    #[error("background has {len} values, not a multiple of its {n_features} features")]
    RaggedBackground { len: usize, n_features: usize },
    #[error("{what} row {row}, feature {feature}: value {value} is not finite")]
    NonFinite {
        what: &'static str,
        row: usize,
        feature: usize,
        value: f64,
    },
    #[error("{len} state values are not whole rows of {n_features} features")]
    RaggedStates { len: usize, n_features: usize },
    #[error("background weights: {0}")]
    BadWeights(String),
    #[error("{what} has {got} features, the model takes {want}")]
    FeatureCount {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error("the network {0}")]
    BadNetwork(String),
    #[error("k-means summary to K = 0 centroids: K must be at least 1")]
    ZeroCentroids,
    #[error(
        "exact enumeration of {0} varying features (2^{0} coalitions) is too large; \
         the limit is {max} (use the kernel method)",
        max = crate::exact::MAX_EXACT_FEATURES
    )]
    TooManyFeatures(usize),
    #[error("kernel SHAP needs at least 1 sample")]
    ZeroSamples,
    #[error("kernel SHAP: the weighted least-squares system is singular")]
    Singular,
    #[error("could not start the worker threads: {0}")]
    ThreadPool(String),
    #[error("unknown method '{0}' (expected exact, kernel, deep or baseline)")]
    UnknownMethod(String),
}
