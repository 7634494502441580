//! ONNX actors: a policy trained elsewhere (Stable-Baselines3, CleanRL, RLlib, plain PyTorch)
//! and exported to ONNX drives the suite and is explained without conversion by hand.
//!
//! * [`load_actor`]: one entry point for every model file; `.onnx` files (or files whose bytes
//!   are not safetensors but look like protobuf) load here, everything else through
//!   [`ActorModel::load`].
//! * The graph takes one input, the state `[N, M]` (free or fixed N) or `[M]`, and has one
//!   output, the normalized action (one value per state). What the input means comes from the
//!   `rlshap.*` metadata or a sidecar JSON file ([`meta`]).
//! * A chain of dense layers ([`chain`]) is extracted into the native [`rlshap_nn::Mlp`]
//!   (normalization folded into the first layer when the graph takes raw values, a clip to
//!   [−1, 1] appended when the output is not bounded), checked against tract's evaluation of
//!   the graph, and runs at native speed with every explainer. Any other graph runs through
//!   tract ([`graph`]); exact and kernel SHAP evaluate it in batches, DeepSHAP is refused
//!   naming the node that is not a dense layer ([`build_explainer`]).
//! * [`export`] writes a dense actor as ONNX, [`import`] reads a dense ONNX actor into the
//!   safetensors format.

pub mod chain;
pub mod export;
pub mod graph;
pub mod meta;
pub mod proto;

use graph::{InputSpace, TractNet};
use nalgebra::{DMatrix, DVector};
use prost::Message;
use rlshap_nn::model::{Background, ModelError, ModelProblem, OnnxSource};
use rlshap_nn::{Activation, ActorModel, ExternalNet, Layer, Mlp};
use rlshap_shap::{
    BackgroundSet, ExactExplainer, Explainer, KernelExplainer, Method, Model, Options, Precision,
    ShapError,
};
use sha2::{Digest, Sha256};
use std::path::Path;
use std::sync::Arc;

/// The largest ONNX file read (256 MiB).
pub const MAX_FILE: u64 = 256 << 20;
/// Largest difference allowed between the extracted layers and tract's evaluation of the
/// graph, relative to `1 + |y|` (f32 arithmetic in a different order).
const AGREEMENT: f64 = 1e-4;

/// Is `path` an ONNX file (by its extension, else by its first bytes)?
pub fn is_onnx(path: &Path) -> bool {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("onnx"))
    {
        return true;
    }
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("safetensors"))
    {
        return false;
    }
    // safetensors: 8-byte header length, then '{'. ONNX: protobuf field 1 (ir_version, varint).
    let mut head = [0u8; 9];
    use std::io::Read;
    match std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)) {
        Ok(()) => head[0] == 0x08 && head[8] != b'{',
        Err(_) => false,
    }
}

/// Loads any actor file: ONNX ([`load_onnx`]) or safetensors ([`ActorModel::load`]).
pub fn load_actor(path: &Path) -> Result<ActorModel, ModelError> {
    if is_onnx(path) {
        load_onnx(path)
    } else {
        ActorModel::load(path)
    }
}

fn err(path: &Path, problem: impl Into<String>) -> ModelError {
    ModelError {
        path: path.to_path_buf(),
        problem: ModelProblem::Invalid(problem.into()),
    }
}

/// Reads, validates and prepares an ONNX actor. Errors name the file and the problem.
pub fn load_onnx(path: &Path) -> Result<ActorModel, ModelError> {
    let io = |e: std::io::Error| ModelError {
        path: path.to_path_buf(),
        problem: ModelProblem::Io(e),
    };
    let md = std::fs::metadata(path).map_err(io)?;
    if md.len() > MAX_FILE {
        return Err(err(
            path,
            format!("{} bytes, larger than the limit of {MAX_FILE}", md.len()),
        ));
    }
    let bytes = std::fs::read(path).map_err(io)?;
    from_onnx_bytes(&bytes, path).map_err(|p| err(path, p))
}

/// [`load_onnx`] of the file's bytes (`path` names the file and locates the sidecar).
pub fn from_onnx_bytes(bytes: &[u8], path: &Path) -> Result<ActorModel, String> {
    if bytes.is_empty() {
        return Err("empty file, not an ONNX model".into());
    }
    let proto = pb::ModelProto::decode(bytes).map_err(|e| {
        format!("not a valid ONNX file (the protobuf does not decode: {e}); truncated or corrupt?")
    })?;
    let g = proto
        .graph
        .as_ref()
        .ok_or("not an ONNX model: the file has no graph (truncated or corrupt?)")?;
    if proto.ir_version <= 0 {
        return Err("not an ONNX model: ir_version is missing".into());
    }
    let props: Vec<(String, String)> = proto
        .metadata_props
        .iter()
        .map(|p| (p.key.clone(), p.value.clone()))
        .collect();
    let meta = meta::read(&props, path)?;
    let m = meta.feature_names.len();

    let (input, _output) = proto::io(g)?;
    let (elem, dims) = proto::value_shape(input);
    if elem != Some(proto::FLOAT) {
        return Err(format!(
            "the graph input '{}' has element type {}; an actor takes float32 (1)",
            input.name,
            elem.map_or("unknown".into(), |e| e.to_string())
        ));
    }
    let dims = dims.ok_or_else(|| {
        format!(
            "the graph input '{}' has no shape; declare it as [N, {m}]",
            input.name
        )
    })?;
    let width = match dims.as_slice() {
        [d] | [_, d] => d.clone(),
        _ => {
            return Err(format!(
                "the graph input '{}' has shape {}; expected [N, {m}] or [{m}]",
                input.name,
                proto::shape_text(&dims)
            ))
        }
    };
    if width != proto::Dim::Fixed(m) {
        return Err(format!(
            "the graph input '{}' has shape {} but the metadata names {m} features; the last axis must be {m}",
            input.name,
            proto::shape_text(&dims)
        ));
    }
    for t in &g.initializer {
        proto::tensor(t).map(|_| ()).or_else(|e| {
            if e.contains("data type") {
                Ok(())
            } else {
                Err(e)
            }
        })?;
    }

    let digest: String = Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    let space = if meta.input_normalized {
        InputSpace::Normalized
    } else {
        InputSpace::Raw {
            min: meta.input_min.clone(),
            span: meta
                .input_min
                .iter()
                .zip(&meta.input_max)
                .map(|(lo, hi)| hi - lo)
                .collect(),
        }
    };
    let dense = chain::extract(g, &input.name, m);
    let not_dense = match &dense {
        Ok(_) => String::new(),
        Err(chain::NotDense(why)) => why.clone(),
    };
    let net = TractNet::new(&proto, &dims, m, space, not_dense, digest.clone())?;

    let mut metadata = meta.other.clone();
    metadata.insert(
        "name".into(),
        meta.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map_or("actor".into(), |s| s.to_string_lossy().to_string())
        }),
    );
    metadata.insert("format".into(), "onnx".into());
    if let Some(u) = &meta.feature_units {
        metadata.insert(
            "feature_units".into(),
            serde_json::to_string(u).map_err(|e| e.to_string())?,
        );
    }
    if !proto.producer_name.is_empty() {
        metadata.insert(
            "onnx_producer".into(),
            format!("{} {}", proto.producer_name, proto.producer_version)
                .trim()
                .to_string(),
        );
    }
    let background = meta
        .background
        .as_ref()
        .map(|(states, weights)| Background {
            n_features: m,
            states: states.clone(),
            weights: weights.clone(),
        });
    let mut model = ActorModel {
        actor: Mlp { layers: vec![] },
        feature_names: meta.feature_names.clone(),
        input_min: meta.input_min.clone(),
        input_max: meta.input_max.clone(),
        background,
        metadata,
        clip_appended: false,
        onnx: None,
    };
    let source = |graph: Option<Arc<dyn ExternalNet>>| OnnxSource {
        file: path.to_path_buf(),
        sha256: digest.clone(),
        graph,
    };
    match dense {
        Ok(layers) => {
            let (mlp, clip) = to_mlp(&layers, &meta)?;
            model.actor = mlp;
            model.clip_appended = clip;
            model.onnx = Some(source(None));
            check_agreement(&model, &net)?;
        }
        Err(_) => {
            // A first evaluation: wrong output shapes and runtime failures show here.
            let x = vec![0.5; 2 * m];
            let mut y = [0.0; 2];
            net.try_eval(&x, 2, &mut y)?;
            if !y.iter().all(|v| v.is_finite()) {
                return Err(format!(
                    "the graph gives {} for the middle of the input box",
                    y[0]
                ));
            }
            model.onnx = Some(source(Some(Arc::new(net))));
        }
    }
    model.validate().map_err(|e| e.to_string())?;
    Ok(model)
}

/// The native network of extracted layers, on normalized inputs; `true` when a clip to
/// [−1, 1] was appended.
fn to_mlp(layers: &[chain::Dense], meta: &meta::ActorMeta) -> Result<(Mlp<f32>, bool), String> {
    let mut layers = layers.to_vec();
    if let Some(last) = layers.last() {
        if last.n_out != 1 {
            return Err(format!(
                "the graph's output has {} values per state; an actor has one (the normalized action)",
                last.n_out
            ));
        }
    }
    if !meta.input_normalized {
        // The graph takes raw = min + x·span: fold that into the first layer.
        let first = &mut layers[0];
        let n_in = first.n_in;
        for (row, bias) in first
            .weight
            .chunks_exact_mut(n_in)
            .zip(first.bias.iter_mut())
        {
            for ((w, lo), hi) in row.iter_mut().zip(&meta.input_min).zip(&meta.input_max) {
                *bias += *w * lo;
                *w *= hi - lo;
            }
        }
    }
    let bounded = match layers.last() {
        Some(l) if l.activation == Activation::Tanh => true,
        Some(l) if l.activation == Activation::Identity && layers.len() >= 2 => {
            layers[layers.len() - 2].activation == Activation::Tanh
                && l.bias[0].abs() + l.weight.iter().map(|w| w.abs()).sum::<f64>() <= 1.0
        }
        _ => false,
    };
    if !bounded {
        // clip(y) = relu(y + 1) − relu(y − 1) − 1, exact and explainable by every method.
        layers.push(chain::Dense {
            n_in: 1,
            n_out: 2,
            weight: vec![1.0, 1.0],
            bias: vec![1.0, -1.0],
            activation: Activation::Relu,
        });
        layers.push(chain::Dense {
            n_in: 2,
            n_out: 1,
            weight: vec![1.0, -1.0],
            bias: vec![-1.0],
            activation: Activation::Identity,
        });
    }
    let mlp = Mlp {
        layers: layers
            .iter()
            .map(|d| Layer {
                weight: DMatrix::from_row_slice(
                    d.n_out,
                    d.n_in,
                    &d.weight.iter().map(|&w| w as f32).collect::<Vec<_>>(),
                ),
                bias: DVector::from_vec(d.bias.iter().map(|&b| b as f32).collect()),
                activation: d.activation,
            })
            .collect(),
    };
    if !mlp.is_finite() {
        return Err("the dense layers have a NaN or infinite weight".into());
    }
    Ok((mlp, !bounded))
}

/// Evaluates the extracted layers and the graph (through tract) on the same inputs.
fn check_agreement(model: &ActorModel, net: &TractNet) -> Result<(), String> {
    let m = model.n_inputs();
    // Corners and a deterministic spread over the input box, plus the stored background.
    let mut rows: Vec<f64> = Vec::new();
    let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
    for r in 0..32 {
        for _ in 0..m {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            rows.push(match r {
                0 => 0.0,
                1 => 1.0,
                _ => u * 1.5 - 0.25,
            });
        }
    }
    if let Some(bg) = &model.background {
        for raw in bg.states.chunks_exact(m).take(64) {
            let mut x = vec![0.0; m];
            model.normalize(raw, &mut x);
            rows.extend(x);
        }
    }
    let n = rows.len() / m;
    let mut want = vec![0.0; n];
    net.try_eval(&rows, n, &mut want)?;
    let keep = if model.clip_appended {
        model.actor.layers.len() - 2
    } else {
        model.actor.layers.len()
    };
    let head = Mlp {
        layers: model.actor.layers[..keep].to_vec(),
    };
    let xf: Vec<f32> = rows.iter().map(|&v| v as f32).collect();
    let got = head.forward_batch(&xf, n);
    for (r, (g, w)) in got.iter().zip(&want).enumerate() {
        let g = *g as f64;
        if !w.is_finite() || (g - w).abs() > AGREEMENT * (1.0 + w.abs()) {
            return Err(format!(
                "internal check failed: the extracted dense layers give {g} but the graph gives {w} at test row {r}"
            ));
        }
    }
    Ok(())
}

/// The SHAP model of a graph actor: its output clipped to [−1, 1], like the action.
pub struct GraphModel(pub Arc<dyn ExternalNet>);

impl Model for GraphModel {
    fn n_inputs(&self) -> usize {
        self.0.n_inputs()
    }
    fn eval_batch(&self, x: &[f64], rows: usize, out: &mut [f64]) {
        self.0.eval(x, rows, out);
        for o in out.iter_mut().take(rows) {
            *o = o.clamp(-1.0, 1.0);
        }
    }
}

/// The explainer of any actor: [`rlshap_shap::build_actor_explainer`] for dense layers; for a
/// graph, exact, kernel and baseline over batched graph evaluations, and DeepSHAP refused with
/// the node that is not a dense layer. `precision` applies to dense layers (a graph runs in
/// its own f32).
pub fn build_explainer(
    method: Method,
    model: &ActorModel,
    precision: Precision,
    bg: &BackgroundSet,
    opts: &Options,
) -> Result<Box<dyn Explainer + Send>, ShapError> {
    let Some(g) = model.graph() else {
        return rlshap_shap::build_actor_explainer(method, &model.actor, precision, bg, opts);
    };
    let gm = || GraphModel(g.clone());
    Ok(match method {
        Method::Exact => {
            Box::new(ExactExplainer::for_model(gm(), bg)?.with_parallel(opts.parallel_coalitions))
        }
        Method::Baseline => {
            let one = BackgroundSet::new(bg.n_features(), bg.mean(), None)?;
            Box::new(ExactExplainer::for_model(gm(), &one)?.with_parallel(opts.parallel_coalitions))
        }
        Method::Kernel => {
            let samples = opts
                .samples
                .unwrap_or(rlshap_shap::default_samples(g.n_inputs()));
            Box::new(
                KernelExplainer::for_model(gm(), bg, samples)?
                    .with_seed(opts.seed)
                    .with_parallel(opts.parallel_coalitions),
            )
        }
        Method::Amortized => {
            return Err(ShapError::BadNetwork(format!(
                "is an ONNX graph that is not a chain of dense layers ({}); the amortized explainer is trained over dense layers; use --method exact or kernel",
                g.not_dense()
            )))
        }
        Method::Deep => {
            return Err(ShapError::BadNetwork(format!(
                "is an ONNX graph that is not a chain of dense layers ({}); DeepSHAP needs Gemm or MatMul + Add layers with Relu/Tanh (and an elementwise Mul/Add scaling); use --method exact or kernel",
                g.not_dense()
            )))
        }
    })
}

pub use export::{export, import};
pub use tract_onnx::pb;
