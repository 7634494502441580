//! The actor model file: a safetensors file with the actor's weights (F32, PyTorch layout),
//! the input normalization, the feature names and, optionally, a background set of raw states
//! for explanations.
//!
//! | tensor | dtype | shape |
//! |---|---|---|
//! | `actor.l1.weight` | F32 | `[H1, n_in]` |
//! | `actor.l1.bias` | F32 | `[H1]` |
//! | `actor.l2.weight` | F32 | `[H2, H1]` |
//! | `actor.l2.bias` | F32 | `[H2]` |
//! | `actor.out.weight` | F32 | `[1, H2]` |
//! | `actor.out.bias` | F32 | `[1]` |
//! | `background.states` (optional) | F64 | `[K, n_in]`, raw physical units |
//! | `background.weights` (optional) | F64 | `[K]` |
//!
//! `__metadata__`: `feature_names`, `input_min`, `input_max` as JSON-array strings (required),
//! and, written by the trainer, `format` = `rlshap-actor-v1`, `rlshap_version`, `config`,
//! `seed`, `steps`, `eval_mean_return`, `architecture`. The network is
//! `tanh(out(relu(l2(relu(l1(x))))))` with `x = (raw − input_min) / (input_max − input_min)`.
//!
//! Dense chains of other depths (from ONNX, `rlshap import-onnx`) use the same format with
//! hidden layers `l1 … lK` and an `activations` metadata entry (JSON array, one of `relu`,
//! `tanh`, `identity` per layer); without it every hidden layer is ReLU and `out` is tanh.
//! An actor may also be evaluated outside this crate ([`ExternalNet`], an ONNX graph that is
//! not a dense chain); then `actor` has no layers and [`ActorModel::act`] calls the graph.

use crate::tensor_file::{TensorError, TensorReader, TensorWriter};
use crate::{Activation, Layer, Mlp};
use nalgebra::{DMatrix, DVector};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The format tag written to `__metadata__["format"]`.
pub const FORMAT: &str = "rlshap-actor-v1";

/// Metadata keys that [`ActorModel`] keeps in its own fields.
const FIELD_KEYS: [&str; 5] = [
    "feature_names",
    "input_min",
    "input_max",
    "activations",
    CLIP_KEY,
];
/// Metadata flag (`"true"`): the actor's last two layers clip the output to [−1, 1]
/// (appended to an ONNX graph's unbounded output, see [`ActorModel::output`]).
const CLIP_KEY: &str = "output_clip_appended";

/// The largest magnitude a model's input bound may have (1e6: a million m, m/s or m/s²).
pub const MAX_BOUND: f64 = 1e6;
/// The smallest `input_max − input_min` (1e-3): a narrower span overflows the normalized
/// input in f32 for ordinary values.
pub const MIN_SPAN: f64 = 1e-3;
/// The most dense layers an actor may have.
pub const MAX_LAYERS: usize = 64;

/// The tensor-name stem of layer `i` of `n`: `l1 … l(n−1)`, then `out`.
fn layer_name(i: usize, n: usize) -> String {
    if i + 1 == n {
        "out".into()
    } else {
        format!("l{}", i + 1)
    }
}

/// An actor network evaluated outside this crate (an ONNX graph that is not a chain of dense
/// layers). Its input is the min-max normalized state, like [`ActorModel::actor`]'s.
pub trait ExternalNet: Send + Sync + std::fmt::Debug {
    /// Number of inputs.
    fn n_inputs(&self) -> usize;
    /// The graph's output (not clipped) for each of `rows` normalized inputs (row-major
    /// `[rows, n_inputs]`) into `out[..rows]`; NaN for a row the graph could not evaluate.
    fn eval(&self, x: &[f64], rows: usize, out: &mut [f64]);
    /// What keeps it from being a dense chain (e.g. "node 'conv0' (Conv)").
    fn not_dense(&self) -> &str;
    /// A stable id of the graph (hex digest of the file).
    fn digest(&self) -> &str;
}

/// Where an actor loaded from ONNX came from and how it runs.
#[derive(Debug, Clone)]
pub struct OnnxSource {
    /// The ONNX file.
    pub file: PathBuf,
    /// SHA-256 of the file, hex.
    pub sha256: String,
    /// `Some`: the graph is not a dense chain and runs through this evaluator (then
    /// `ActorModel::actor` has no layers).
    pub graph: Option<Arc<dyn ExternalNet>>,
}

impl PartialEq for OnnxSource {
    fn eq(&self, o: &Self) -> bool {
        self.file == o.file
            && self.sha256 == o.sha256
            && match (&self.graph, &o.graph) {
                (None, None) => true,
                (Some(a), Some(b)) => Arc::ptr_eq(a, b),
                _ => false,
            }
    }
}

/// A model file could not be read, parsed or written; the message names the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct ModelError {
    pub path: PathBuf,
    #[source]
    pub problem: ModelProblem,
}

impl ModelError {
    fn new(path: &Path, problem: impl Into<ModelProblem>) -> Self {
        ModelError {
            path: path.to_path_buf(),
            problem: problem.into(),
        }
    }
}

/// What is wrong with a model's bytes (or with writing them); [`ModelError`] adds the file.
#[derive(Debug, thiserror::Error)]
pub enum ModelProblem {
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Tensor(#[from] TensorError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("unexpected tensor '{0}'")]
    UnexpectedTensor(String),
    #[error("unsupported format '{0}' (this version reads {FORMAT})")]
    UnsupportedFormat(String),
    #[error("metadata key '{0}' is missing")]
    MissingMetadata(String),
    #[error("metadata key '{key}' is not a valid JSON array: {source}")]
    Metadata {
        key: String,
        #[source]
        source: serde_json::Error,
    },
    #[error("encoding metadata: {0}")]
    Encode(#[source] serde_json::Error),
    /// The weights, shapes, names, bounds or background break an invariant of the format.
    #[error("{0}")]
    Invalid(String),
}

/// An atomic write that failed: writing the temporary file, or renaming it over the target.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("writing {}: {source}", tmp.display())]
    Write {
        tmp: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("renaming {} to {}: {source}", tmp.display(), path.display())]
    Rename {
        tmp: PathBuf,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Reference states for explanations (SHAP background), raw physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    pub n_features: usize,
    /// Row-major `[K, n_features]`.
    pub states: Vec<f64>,
    /// Optional per-state weights `[K]`.
    pub weights: Option<Vec<f64>>,
}

impl Background {
    /// Number of states `K`.
    pub fn len(&self) -> usize {
        self.states.len().checked_div(self.n_features).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A trained actor with everything needed to run and explain it.
#[derive(Debug, Clone, PartialEq)]
pub struct ActorModel {
    pub actor: Mlp<f32>,
    pub feature_names: Vec<String>,
    pub input_min: Vec<f64>,
    pub input_max: Vec<f64>,
    pub background: Option<Background>,
    /// All other `__metadata__` entries.
    pub metadata: BTreeMap<String, String>,
    /// The actor's last two layers are a clip of the output to [−1, 1] appended by the ONNX
    /// loader (the graph's own output was not bounded); [`ActorModel::output`] leaves them out.
    pub clip_appended: bool,
    /// Set when the actor was loaded from an ONNX file.
    pub onnx: Option<OnnxSource>,
}

impl ActorModel {
    /// Reads and validates a model file.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let bytes = std::fs::read(path).map_err(|e| ModelError::new(path, e))?;
        Self::from_bytes(&bytes).map_err(|p| ModelError::new(path, p))
    }

    /// Validates and writes the model file (atomically: temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let bytes = self.to_bytes().map_err(|p| ModelError::new(path, p))?;
        write_atomic(path, &bytes).map_err(|e| ModelError::new(path, e))
    }

    /// Parses and validates a model from the bytes of a file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelProblem> {
        let r = TensorReader::parse(bytes)?;
        let mut n_hidden = 0usize;
        for name in r.names() {
            let layer = name.strip_prefix("actor.").and_then(|n| {
                n.strip_suffix(".weight")
                    .or_else(|| n.strip_suffix(".bias"))
            });
            let hidden = layer
                .and_then(|l| l.strip_prefix('l'))
                .filter(|d| !d.is_empty() && d.len() <= 3 && !d.starts_with('0'))
                .and_then(|d| d.parse::<usize>().ok());
            let known = layer == Some("out")
                || hidden.is_some()
                || name == "background.states"
                || name == "background.weights";
            if !known {
                return Err(ModelProblem::UnexpectedTensor(name));
            }
            n_hidden = n_hidden.max(hidden.unwrap_or(0));
        }
        let mut meta = r.metadata.clone();
        if let Some(f) = meta.get("format") {
            if f.starts_with("rlshap-actor-") && f != FORMAT {
                return Err(ModelProblem::UnsupportedFormat(f.clone()));
            }
        }
        let feature_names: Vec<String> = json_meta(&meta, "feature_names")?;
        let input_min: Vec<f64> = json_meta(&meta, "input_min")?;
        let input_max: Vec<f64> = json_meta(&meta, "input_max")?;
        // Without `activations` the v1 network: l1, l2 (ReLU), out (tanh).
        let activations: Vec<Activation> = match meta.get("activations") {
            None => vec![Activation::Relu, Activation::Relu, Activation::Tanh],
            Some(_) => {
                let names: Vec<String> = json_meta(&meta, "activations")?;
                if !(1..=MAX_LAYERS).contains(&names.len()) {
                    return Err(ModelProblem::Invalid(format!(
                        "metadata key 'activations' names {} activations, expected 1 to {MAX_LAYERS} (one per layer)",
                        names.len()
                    )));
                }
                names
                    .iter()
                    .map(|n| {
                        Activation::from_name(n).ok_or_else(|| {
                            ModelProblem::Invalid(format!(
                                "metadata key 'activations': unknown activation '{n}' (relu, tanh or identity)"
                            ))
                        })
                    })
                    .collect::<Result<_, _>>()?
            }
        };
        let n_layers = activations.len();
        if n_hidden + 1 > n_layers {
            return Err(ModelProblem::Invalid(format!(
                "unexpected tensor 'actor.l{n_hidden}.weight': the actor has {n_layers} layers (metadata 'activations')"
            )));
        }
        let clip_appended = meta.get(CLIP_KEY).is_some_and(|v| v == "true");
        for k in FIELD_KEYS {
            meta.remove(k);
        }

        let mut layers = Vec::with_capacity(n_layers);
        let mut n_prev: Option<usize> = None;
        for (i, activation) in activations.into_iter().enumerate() {
            let l = layer_name(i, n_layers);
            let wname = format!("actor.{l}.weight");
            let bname = format!("actor.{l}.bias");
            let (ws, w) = r.f32(&wname, None)?;
            if ws.len() != 2 {
                return Err(ModelProblem::Invalid(format!(
                    "tensor '{wname}' has shape {ws:?}, expected 2 dimensions"
                )));
            }
            let (n_out, n_in) = (ws[0], ws[1]);
            if let Some(p) = n_prev {
                if n_in != p {
                    return Err(ModelProblem::Invalid(format!(
                        "tensor '{wname}' has shape {ws:?}, expected [_, {p}] to follow the previous layer"
                    )));
                }
            }
            if i + 1 == n_layers && n_out != 1 {
                return Err(ModelProblem::Invalid(format!(
                    "tensor '{wname}' has shape {ws:?}, expected [1, {n_in}] (one action)"
                )));
            }
            if n_out == 0 || n_in == 0 {
                return Err(ModelProblem::Invalid(format!(
                    "tensor '{wname}' has an empty shape {ws:?}"
                )));
            }
            let (_, b) = r.f32(&bname, Some(&[n_out]))?;
            if let Some(j) = w.iter().position(|x| !x.is_finite()) {
                return Err(ModelProblem::Invalid(format!(
                    "tensor '{wname}' has a non-finite value at element {j}"
                )));
            }
            if let Some(j) = b.iter().position(|x| !x.is_finite()) {
                return Err(ModelProblem::Invalid(format!(
                    "tensor '{bname}' has a non-finite value at element {j}"
                )));
            }
            // PyTorch [out, in] row-major = column-major [in, out]; we need column-major
            // [out, in], i.e. the row-major buffer read as rows.
            layers.push(Layer {
                weight: DMatrix::from_row_slice(n_out, n_in, &w),
                bias: DVector::from_vec(b),
                activation,
            });
            n_prev = Some(n_out);
        }
        let actor = Mlp { layers };
        let n_in = actor.n_inputs();

        let background = if r.has("background.states") {
            let (s, states) = r.f64("background.states", None)?;
            if s.len() != 2 || s[1] != n_in || s[0] == 0 {
                return Err(ModelProblem::Invalid(format!(
                    "tensor 'background.states' has shape {s:?}, expected [K, {n_in}] with K > 0"
                )));
            }
            let weights = if r.has("background.weights") {
                Some(r.f64("background.weights", Some(&[s[0]]))?.1)
            } else {
                None
            };
            Some(Background {
                n_features: n_in,
                states,
                weights,
            })
        } else {
            if r.has("background.weights") {
                return Err(ModelProblem::Invalid(
                    "tensor 'background.weights' without 'background.states'".into(),
                ));
            }
            None
        };

        let m = ActorModel {
            actor,
            feature_names,
            input_min,
            input_max,
            background,
            metadata: meta,
            clip_appended,
            onnx: None,
        };
        m.validate()?;
        Ok(m)
    }

    /// The file's bytes (after validation).
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelProblem> {
        self.validate()?;
        if let Some(g) = self.onnx.as_ref().and_then(|o| o.graph.as_ref()) {
            return Err(ModelProblem::Invalid(format!(
                "the actor is an ONNX graph that is not a chain of dense layers ({}); only dense chains can be written as safetensors",
                g.not_dense()
            )));
        }
        let mut w = TensorWriter::new();
        let n_layers = self.actor.layers.len();
        for (i, l) in self.actor.layers.iter().enumerate() {
            let name = layer_name(i, n_layers);
            // Column-major [out, in] storage; PyTorch wants row-major [out, in].
            let t = l.weight.transpose();
            w.f32(
                &format!("actor.{name}.weight"),
                &[l.n_out(), l.n_in()],
                t.as_slice(),
            );
            w.f32(
                &format!("actor.{name}.bias"),
                &[l.n_out()],
                l.bias.as_slice(),
            );
        }
        if let Some(bg) = &self.background {
            w.f64("background.states", &[bg.len(), bg.n_features], &bg.states);
            if let Some(wt) = &bg.weights {
                w.f64("background.weights", &[wt.len()], wt);
            }
        }
        w.metadata = self.metadata.clone();
        w.metadata
            .entry("format".into())
            .or_insert_with(|| FORMAT.into());
        let sizes: Vec<String> = std::iter::once(self.actor.n_inputs())
            .chain(self.actor.layers.iter().map(Layer::n_out))
            .map(|n| n.to_string())
            .collect();
        let default_acts = self.actor.layers.iter().enumerate().all(|(i, l)| {
            l.activation
                == if i + 1 == n_layers {
                    Activation::Tanh
                } else {
                    Activation::Relu
                }
        }) && n_layers == 3;
        if default_acts {
            w.metadata.insert(
                "architecture".into(),
                format!(
                    "{} (ReLU hidden, tanh output; weight [out, in], y = x @ weight.T + bias)",
                    sizes.join(" -> ")
                ),
            );
        } else {
            let acts: Vec<&str> = self
                .actor
                .layers
                .iter()
                .map(|l| l.activation.name())
                .collect();
            w.metadata.insert(
                "architecture".into(),
                format!(
                    "{} (activations {}; weight [out, in], y = x @ weight.T + bias)",
                    sizes.join(" -> "),
                    acts.join(", ")
                ),
            );
            w.metadata.insert(
                "activations".into(),
                serde_json::to_string(&acts).map_err(ModelProblem::Encode)?,
            );
        }
        if self.clip_appended {
            w.metadata.insert(CLIP_KEY.into(), "true".into());
        }
        w.metadata.insert(
            "feature_names".into(),
            serde_json::to_string(&self.feature_names).map_err(ModelProblem::Encode)?,
        );
        w.metadata.insert(
            "input_min".into(),
            serde_json::to_string(&self.input_min).map_err(ModelProblem::Encode)?,
        );
        w.metadata.insert(
            "input_max".into(),
            serde_json::to_string(&self.input_max).map_err(ModelProblem::Encode)?,
        );
        Ok(w.serialize()?)
    }

    /// Checks the invariants that [`ActorModel::load`] guarantees.
    pub fn validate(&self) -> Result<(), ModelProblem> {
        let layers = &self.actor.layers;
        let graph = self.onnx.as_ref().and_then(|o| o.graph.as_ref());
        let n_layers = layers.len();
        match graph {
            Some(_) if n_layers != 0 => {
                return Err(ModelProblem::Invalid(
                    "an actor evaluated by an external graph has no dense layers".into(),
                ))
            }
            None if !(1..=MAX_LAYERS).contains(&n_layers) => {
                return Err(ModelProblem::Invalid(format!(
                    "actor has {n_layers} layers, expected 1 to {MAX_LAYERS}"
                )))
            }
            _ => {}
        }
        for (i, pair) in layers.windows(2).enumerate() {
            if pair[1].n_in() != pair[0].n_out() {
                return Err(ModelProblem::Invalid(format!(
                    "layer {} has {} inputs but layer {} has {} outputs",
                    layer_name(i + 1, n_layers),
                    pair[1].n_in(),
                    layer_name(i, n_layers),
                    pair[0].n_out()
                )));
            }
        }
        for (i, l) in layers.iter().enumerate() {
            if l.bias.len() != l.n_out() {
                return Err(ModelProblem::Invalid(format!(
                    "layer {}: bias length {} != {} outputs",
                    layer_name(i, n_layers),
                    l.bias.len(),
                    l.n_out()
                )));
            }
        }
        if graph.is_none() && self.actor.n_outputs() != 1 {
            return Err(ModelProblem::Invalid(format!(
                "actor has {} outputs, expected 1",
                self.actor.n_outputs()
            )));
        }
        if !self.actor.is_finite() {
            return Err(ModelProblem::Invalid(
                "actor weights contain NaN or infinity".into(),
            ));
        }
        let n_in = self.n_inputs();
        if self.feature_names.len() != n_in {
            return Err(ModelProblem::Invalid(format!(
                "feature_names has {} names but the actor has {n_in} inputs",
                self.feature_names.len()
            )));
        }
        if self.input_min.len() != n_in || self.input_max.len() != n_in {
            return Err(ModelProblem::Invalid(format!(
                "input_min/input_max have {}/{} values but the actor has {n_in} inputs",
                self.input_min.len(),
                self.input_max.len()
            )));
        }
        for (i, name) in self.feature_names.iter().enumerate() {
            if name.trim().is_empty() {
                return Err(ModelProblem::Invalid(format!("feature name {i} is empty")));
            }
            if self.feature_names[..i].contains(name) {
                return Err(ModelProblem::Invalid(format!(
                    "feature name '{name}' appears twice"
                )));
            }
            let (lo, hi) = (self.input_min[i], self.input_max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ModelProblem::Invalid(format!(
                    "feature '{name}': bounds [{lo}, {hi}] must be finite with min < max"
                )));
            }
            // Physical sanity: the inputs are speeds, accelerations, distances and factors;
            // the normalized input `(x − min)/(max − min)` is computed for an f32 actor.
            if lo.abs() > MAX_BOUND || hi.abs() > MAX_BOUND || hi - lo < MIN_SPAN {
                return Err(ModelProblem::Invalid(format!(
                    "feature '{name}': bounds [{lo:e}, {hi:e}] are outside the sane range (|bound| ≤ {MAX_BOUND:e}, max − min ≥ {MIN_SPAN:e})"
                )));
            }
        }
        if let Some(bg) = &self.background {
            if bg.n_features != n_in || bg.states.is_empty() || bg.states.len() % n_in != 0 {
                return Err(ModelProblem::Invalid(format!(
                    "background has {} values for {} features, expected K x {n_in}",
                    bg.states.len(),
                    bg.n_features
                )));
            }
            if let Some(j) = bg.states.iter().position(|x| !x.is_finite()) {
                return Err(ModelProblem::Invalid(format!(
                    "background.states has a non-finite value at element {j}"
                )));
            }
            if let Some(w) = &bg.weights {
                if w.len() != bg.len() {
                    return Err(ModelProblem::Invalid(format!(
                        "background.weights has {} values for {} states",
                        w.len(),
                        bg.len()
                    )));
                }
                if w.iter().any(|x| !x.is_finite() || *x < 0.0) {
                    return Err(ModelProblem::Invalid(
                        "background.weights must be finite and non-negative".into(),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Number of actor inputs.
    pub fn n_inputs(&self) -> usize {
        match self.graph() {
            Some(g) => g.n_inputs(),
            None => self.actor.n_inputs(),
        }
    }

    /// The external graph that evaluates this actor, if it is not a dense chain.
    pub fn graph(&self) -> Option<&Arc<dyn ExternalNet>> {
        self.onnx.as_ref().and_then(|o| o.graph.as_ref())
    }

    /// `(raw − min) / (max − min)` per feature, not clipped. `raw` and `out` hold
    /// `n_inputs` values (extra values are ignored).
    pub fn normalize(&self, raw: &[f64], out: &mut [f64]) {
        for (((o, r), lo), hi) in out
            .iter_mut()
            .zip(raw)
            .zip(&self.input_min)
            .zip(&self.input_max)
        {
            *o = (r - lo) / (hi - lo);
        }
    }

    /// The action for one raw state of `n_inputs` values: the network's output, in [−1, 1]
    /// (tanh, or the clip an ONNX actor's unbounded output gets). NaN when it cannot be
    /// computed.
    pub fn act(&self, raw: &[f64]) -> f64 {
        if let Some(g) = self.graph() {
            return self.graph_output(g, raw).clamp(-1.0, 1.0);
        }
        self.forward_layers(raw, self.actor.layers.len())
    }

    /// The network's own output for one raw state, before the clip to [−1, 1] that an ONNX
    /// actor with an unbounded output gets (for other actors the same as [`ActorModel::act`]).
    pub fn output(&self, raw: &[f64]) -> f64 {
        if let Some(g) = self.graph() {
            return self.graph_output(g, raw);
        }
        let n = self.actor.layers.len();
        self.forward_layers(
            raw,
            if self.clip_appended {
                n.saturating_sub(2)
            } else {
                n
            },
        )
    }

    fn graph_output(&self, g: &Arc<dyn ExternalNet>, raw: &[f64]) -> f64 {
        if raw.len() != g.n_inputs() {
            return f64::NAN;
        }
        let mut x = vec![0.0; raw.len()];
        self.normalize(raw, &mut x);
        let mut y = [f64::NAN];
        g.eval(&x, 1, &mut y);
        y[0]
    }

    fn forward_layers(&self, raw: &[f64], n_layers: usize) -> f64 {
        let mut x: Vec<f32> = raw
            .iter()
            .zip(self.input_min.iter().zip(&self.input_max))
            .map(|(r, (lo, hi))| ((r - lo) / (hi - lo)) as f32)
            .collect();
        if x.len() != self.n_inputs() || n_layers == 0 {
            return f64::NAN;
        }
        for l in &self.actor.layers[..n_layers] {
            let mut y = vec![0.0f32; l.n_out()];
            l.forward_into(&x, 1, &mut y);
            x = y;
        }
        x.first().map_or(f64::NAN, |&y| y as f64)
    }

    /// A short stable id: the metadata `name` (or `actor`) and the first 8 hex digits of the
    /// SHA-256 of the weights (layer shapes and little-endian f32 values, PyTorch layout).
    pub fn model_id(&self) -> String {
        let name = self.metadata.get("name").map_or("actor", String::as_str);
        if let Some(g) = self.graph() {
            return format!("{name}-{}", g.digest().get(..8).unwrap_or(g.digest()));
        }
        let mut h = Sha256::new();
        for l in &self.actor.layers {
            h.update((l.n_out() as u64).to_le_bytes());
            h.update((l.n_in() as u64).to_le_bytes());
            for x in l.weight.transpose().iter() {
                h.update(x.to_le_bytes());
            }
            for x in l.bias.iter() {
                h.update(x.to_le_bytes());
            }
        }
        let d = h.finalize();
        let hex: String = d.iter().take(4).map(|b| format!("{b:02x}")).collect();
        format!("{name}-{hex}")
    }
}

fn json_meta<T: serde::de::DeserializeOwned>(
    meta: &BTreeMap<String, String>,
    key: &str,
) -> Result<T, ModelProblem> {
    let s = meta
        .get(key)
        .ok_or_else(|| ModelProblem::MissingMetadata(key.to_string()))?;
    serde_json::from_str(s).map_err(|source| ModelProblem::Metadata {
        key: key.to_string(),
        source,
    })
}

/// Writes `bytes` to a temporary file next to `path`, then renames it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    if let Err(source) = std::fs::write(&tmp, bytes) {
        return Err(WriteError::Write { tmp, source });
    }
    std::fs::rename(&tmp, path).map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        WriteError::Rename {
            tmp: tmp.clone(),
            path: path.to_path_buf(),
            source,
        }
    })
}
