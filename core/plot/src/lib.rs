//! RL-SHAP figures and statistics for one driven route, after Liessner, Dohmen and Wiering,
//! "Explainable Reinforcement Learning for Longitudinal Control": the course (Fig. 3), the
//! single-state SHAP breakdown (Fig. 4) and the RL-SHAP diagram (Fig. 5), plus per-feature
//! numbers ([`summary`]).
//!
//! The input is a plain [`Route`] (no ROS, no bag): one [`RouteStep`] per control step with the
//! policy's action and, where the explainer answered, its [`StepExplanation`]. Rendering is pure
//! Rust (plotters) with the DejaVu Sans font embedded in the binary, so text renders the same on
//! machines without system fonts. Figures come back as PNG or SVG bytes with the pixel rectangles
//! of their panels ([`Figure`]); [`Figure::save`] writes them atomically.
//!
//! ```
//! use rlshap_plot::{colormap, render_rl_shap, Format, RenderOptions, Route, RouteStep, StepExplanation};
//! let steps = (0..50u32)
//!     .map(|i| {
//!         let s = (f64::from(i) / 10.0).sin();
//!         RouteStep {
//!             step: i,
//!             time: f64::from(i) * 0.1,
//!             position: f64::from(i),
//!             velocity: 10.0 + s,
//!             speed_limit: 13.9,
//!             action: 0.1 + 0.5 * s,
//!             explanation: Some(StepExplanation {
//!                 base_value: 0.1,
//!                 model_output: 0.1 + 0.5 * s,
//!                 shap: vec![0.5 * s, 0.0],
//!                 feature_values: vec![10.0 + s, 1.0],
//!             }),
//!         }
//!     })
//!     .collect();
//! let route = Route {
//!     feature_names: vec!["velocity".into(), "energy_factor".into()],
//!     method: "exact".into(),
//!     model_id: "doc".into(),
//!     steps,
//! };
//! let fig = render_rl_shap(&route, &RenderOptions::default(), Format::Png).unwrap();
//! assert!(fig.bytes.starts_with(b"\x89PNG"));
//! assert_eq!(colormap(0.0), colormap::GREY);
//! ```

mod backend;
pub mod colormap;
mod font;
mod learning;
pub mod raster;
mod render;
mod route;
pub mod summary;
pub mod synthetic;

pub use colormap::{colormap, Rgb};
pub use learning::{render_learning_curve, LearningPoint};
pub use render::{
    render_breakdown, render_course, render_rl_shap, render_rl_shap_marked, BASE_LINE,
};
pub use route::{FeatureInfo, StateSelector, PAPER_STATE_M};
pub use summary::{summary, FeatureSummary, Summary};

use serde::Serialize;
use std::path::Path;

/// One control step of a driven route: the state the policy saw and what it did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RouteStep {
    /// Steps since reset (the messages' `step`).
    pub step: u32,
    /// Simulation time, s.
    pub time: f64,
    /// Position along the route, m.
    pub position: f64,
    /// Vehicle speed, m/s.
    pub velocity: f64,
    /// Current speed limit, m/s; NaN where unknown (no preview for the step).
    pub speed_limit: f64,
    /// The policy's action in [−1, 1].
    pub action: f64,
    /// The explainer's answer for this state; `None` where it is missing (dropped, not yet
    /// computed, or no explainer ran).
    pub explanation: Option<StepExplanation>,
}

/// SHAP explanation of one action (the `Explanation` message's numbers).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepExplanation {
    /// Expected action over the background set, `E[f(z)]`.
    pub base_value: f64,
    /// The explainer's evaluation of the actor at this state, `f(x)`.
    pub model_output: f64,
    /// One SHAP value per feature (action units), in [`Route::feature_names`] order.
    pub shap: Vec<f64>,
    /// Raw (physical) feature values, same order.
    pub feature_values: Vec<f64>,
}

/// A driven route with its explanations: the input of every figure and of [`summary`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Route {
    /// The model's input features in order, e.g. `velocity, prev_acceleration,
    /// current_speed_limit, future_speed_limit_1, future_speed_limit_2, future_distance_1,
    /// future_distance_2[, energy_factor]`. Names of [`rlshap_sim::Feature`] get the paper's
    /// Table 1 labels and units; other names are shown as they are.
    pub feature_names: Vec<String>,
    /// SHAP method (`exact`, `kernel`, `deep`, `baseline`).
    pub method: String,
    /// Id of the actor that was explained.
    pub model_id: String,
    /// The steps in driving order.
    pub steps: Vec<RouteStep>,
}

/// Output format of a figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    Png,
    Svg,
}

impl Format {
    /// File extension (`png`, `svg`).
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
}

/// Quantity on the x axis of the course and the RL-SHAP diagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum XAxis {
    /// Position along the route, m (the paper's choice).
    #[default]
    Position,
    /// Simulation time, s.
    Time,
    /// Step number ([`RouteStep::step`]); the paper's notebook plots against the log index.
    Step,
}

/// Options of the route figures (course and RL-SHAP diagram).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RenderOptions {
    pub x_axis: XAxis,
    /// Index into [`Route::steps`] of the state to mark with a dashed vertical line (the state
    /// of the breakdown); `None` draws no marker.
    pub marker: Option<usize>,
}

/// A span of route steps during which a monitor rule was active, marked on the RL-SHAP diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct Alarm {
    /// Index into [`Route::steps`] where the rule fired.
    pub from: usize,
    /// Index where it cleared (or the last step).
    pub to: usize,
    /// ERROR (red) or WARN (orange).
    pub error: bool,
    pub rule: String,
}

/// What a panel of a figure shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanelKind {
    /// Speed and speed limit.
    Speed,
    /// The policy's action (and, in the RL-SHAP diagram, the base value).
    Action,
    /// Feature `i` of [`Route::feature_names`].
    Feature(usize),
    /// The colour bar of the SHAP scale.
    ColorBar,
    /// The waterfall of the single-state breakdown.
    Breakdown,
}

/// Pixel rectangle `[x0, x1) × [y0, y1)` of a panel's plotting area in the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// A panel of a rendered figure and where its plotting area is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Panel {
    pub kind: PanelKind,
    pub area: PixelRect,
}

/// A rendered figure: the encoded image and its layout.
#[derive(Debug, Clone)]
pub struct Figure {
    pub format: Format,
    pub width: u32,
    pub height: u32,
    /// PNG file bytes or SVG text.
    pub bytes: Vec<u8>,
    pub panels: Vec<Panel>,
}

impl Figure {
    /// The plotting area of the first panel of `kind`.
    pub fn panel(&self, kind: PanelKind) -> Option<PixelRect> {
        self.panels.iter().find(|p| p.kind == kind).map(|p| p.area)
    }

    /// Writes the figure to `path` through a temporary file in the same folder (atomic).
    pub fn save(&self, path: &Path) -> Result<(), PlotError> {
        let io = |e: std::io::Error| PlotError::Io {
            path: path.to_path_buf(),
            source: Cause::new(e),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "figure".into());
        let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
        std::fs::write(&tmp, &self.bytes).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }
}

/// Why a figure or summary could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlotError {
    #[error("the route has no steps")]
    EmptyRoute,
    #[error("the route has no explanations (no SHAP values for any step)")]
    NoExplanations,
    #[error("step {step}: {what} has {got} values, the route has {expected} features")]
    FeatureCount {
        step: u32,
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("step {step}: {field} is not finite ({value})")]
    NonFinite {
        step: u32,
        field: String,
        value: f64,
    },
    #[error("{at} m is outside the route ({start:.1} m to {end:.1} m)")]
    OutsideRoute { at: f64, start: f64, end: f64 },
    #[error("no explained step at or past {at} m (the last explained step is at {last:.1} m)")]
    NoExplainedStepPast { at: f64, last: f64 },
    #[error("the route has no step {step} (steps {first} to {last})")]
    NoSuchStep { step: u32, first: u32, last: u32 },
    #[error("step {0} has no explanation")]
    NotExplained(u32),
    #[error("state index {index} is out of range (the route has {len} steps)")]
    BadIndex { index: usize, len: usize },
    #[error("drawing failed: {0}")]
    Draw(#[source] Cause),
    #[error("drawing failed: the embedded DejaVu Sans font did not load")]
    Font,
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: Cause,
    },
    #[error("PNG: {0}")]
    Png(#[source] Cause),
    #[error("PNG: unsupported colour type {0}")]
    PngColour(String),
}

/// The error a [`PlotError`] wraps (I/O, PNG codec, drawing backend), shared so that the
/// error stays comparable (`PartialEq`): two causes are equal when their messages are.
#[derive(Debug, Clone)]
pub struct Cause(std::sync::Arc<dyn std::error::Error + Send + Sync>);

impl Cause {
    pub fn new(e: impl std::error::Error + Send + Sync + 'static) -> Cause {
        Cause(std::sync::Arc::new(e))
    }

    /// A cause known only by its message (a drawing backend's error, generic over the
    /// backend).
    pub fn message(m: String) -> Cause {
        Cause::new(Message(m))
    }

    /// The wrapped error (downcast it to match on its type).
    pub fn get(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        &*self.0
    }
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct Message(String);

impl PartialEq for Cause {
    fn eq(&self, other: &Cause) -> bool {
        self.0.to_string() == other.0.to_string()
    }
}

impl std::fmt::Display for Cause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for Cause {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}
