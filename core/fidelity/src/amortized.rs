//! The amortized explainer (FastSHAP line): a small network trained on the exact Shapley
//! values of states the actor visits predicts `φ(x)` from the state and the action, and its
//! output is projected so that the values add up exactly.
//!
//! Prediction at a state `x` (model-normalized inputs, as every explainer here takes them):
//!
//! 1. `a = f(x)` (the actor's action) and the *players*: the features where `x` differs from at
//!    least one background row (the others are null players, exactly 0 as in the exact
//!    explainer);
//! 2. `o = g([x, a, z/4])`, the network's M outputs (`z`: the actor's output before its tanh,
//!    which tells how saturated the action is);
//! 3. `φ_i = o_i + (a − φ0 − Σ_players o_j) / n_players` for the players, 0 for the others
//!    (the additive efficient normalization of FastSHAP): `φ0 + Σ φ = f(x)` up to rounding.
//!
//! The file holds an ensemble of such networks (trained alike from different seeds); the
//! explanation is the mean of their projected outputs (still additive).
//!
//! Trust region: a state outside the box of the training states (each input beyond the range
//! seen in training by more than [`AmortizedModel::margin`] of the input's normalized span), or
//! where the ensemble's members disagree by more than [`AmortizedModel::disagreement_max`], is
//! explained by the exact explainer instead, and counted ([`AmortizedExplainer::counts`]).
//!
//! The file (`rlshap-amortized-v1`, safetensors) names the actor (`actor_id`) and the
//! background (`background_digest`, SHA-256 of its rows and weights) it was trained for;
//! loading it for another actor or background is an error. Layout: `FORMAT.md` beside this
//! crate's sources is the reference; `models/README.md` documents the shipped files.

use crate::train::{train_regression, TrainConfig, TrainReport};
use rlshap_nn::tensor_file::{TensorReader, TensorWriter};
use rlshap_nn::{Activation, Layer, Mlp, Scalar};
use rlshap_shap::{
    check_mlp, varying_features, BackgroundSet, ExactExplainer, Explainer, Explanation, MlpGame,
    ShapError,
};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

/// The file format name (metadata `format`).
pub const FORMAT: &str = "rlshap-amortized-v1";

/// Default trust margin: 2 % of each input's normalized span beyond the training range.
pub const DEFAULT_MARGIN: f64 = 0.02;

/// A trained amortized explainer, as stored in its file.
#[derive(Debug, Clone, PartialEq)]
pub struct AmortizedModel {
    /// An ensemble of networks `M + 2 → … → M`, each with input `[x (normalized), f(x),
    /// z(x)/4]` (`z`: the actor's output before its last activation) and output the raw
    /// values `o`; the explanation is the mean of their projected outputs.
    pub nets: Vec<Mlp<f32>>,
    /// Exact fallback when the ensemble's members disagree by more than this (max over the
    /// features of the spread of their projected values); `None`: never.
    pub disagreement_max: Option<f64>,
    pub feature_names: Vec<String>,
    /// `ActorModel::model_id()` of the actor it explains.
    pub actor_id: String,
    /// [`background_digest`] of the background it was trained against.
    pub background_digest: String,
    /// Per input (normalized): the smallest and largest value among the training states.
    pub train_min: Vec<f64>,
    pub train_max: Vec<f64>,
    /// Trust margin (share of the normalized span) beyond the training range.
    pub margin: f64,
    /// Provenance and figures (string values; see `FORMAT.md`).
    pub metadata: BTreeMap<String, String>,
}

/// The SHA-256 (hex, first 16 digits) of a background's rows and weights (little-endian f64).
pub fn background_digest(bg: &BackgroundSet) -> String {
    let mut h = Sha256::new();
    h.update((bg.n_features() as u64).to_le_bytes());
    h.update((bg.len() as u64).to_le_bytes());
    for v in bg.rows().iter().chain(bg.weights()) {
        h.update(v.to_le_bytes());
    }
    h.finalize()
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Training data: normalized states with their exact explanations.
#[derive(Debug, Clone)]
pub struct TrainingSet {
    /// Row-major `[N, M]`.
    pub states: Vec<f64>,
    pub exact: Vec<Explanation>,
}

impl AmortizedModel {
    pub fn n_features(&self) -> usize {
        self.feature_names.len()
    }

    /// Trains a model for `model`'s actor against `bg` on `data`: `members` networks, seeds
    /// `cfg.seed`, `cfg.seed + 1`, …; `progress(member, epoch, rmse)`.
    pub fn train(
        model: &rlshap_nn::ActorModel,
        bg: &BackgroundSet,
        data: &TrainingSet,
        cfg: &TrainConfig,
        members: usize,
        progress: &mut dyn FnMut(usize, usize, f64),
    ) -> Result<(Self, TrainReport), String> {
        let actor = &model.actor;
        let actor_id = model.model_id();
        let feature_names = &model.feature_names;
        let m = feature_names.len();
        if m == 0 || bg.n_features() != m {
            return Err(format!(
                "{} feature names for a background of {} features",
                m,
                bg.n_features()
            ));
        }
        let n = data.exact.len();
        if n == 0 || data.states.len() != n * m {
            return Err(format!(
                "{} training states ({} values) for {} explanations",
                data.states.len() / m,
                data.states.len(),
                n
            ));
        }
        let mut inputs = Vec::with_capacity(n * (m + 2));
        let mut targets = Vec::with_capacity(n * m);
        let mut masks = Vec::with_capacity(n * m);
        let mut residual = Vec::with_capacity(n);
        let (mut lo, mut hi) = (vec![f64::INFINITY; m], vec![f64::NEG_INFINITY; m]);
        // The projection targets f(x) − φ0 of this background (the targets may come from a
        // summary of it, whose base value differs slightly).
        let base = base_value(actor, bg);
        for (x, e) in data.states.chunks_exact(m).zip(&data.exact) {
            if e.phi.len() != m {
                return Err(format!("an explanation with {} values", e.phi.len()));
            }
            inputs.extend(net_input(actor, x).1);
            targets.extend_from_slice(&e.phi);
            let players = varying_features(x, bg);
            let mut mask = vec![false; m];
            for i in players {
                mask[i] = true;
            }
            masks.extend(mask);
            residual.push(e.fx - base);
            for i in 0..m {
                lo[i] = lo[i].min(x[i]);
                hi[i] = hi[i].max(x[i]);
            }
        }
        let mut nets = Vec::with_capacity(members.max(1));
        let mut report = None;
        for j in 0..members.max(1) {
            let cfg_j = TrainConfig {
                seed: cfg.seed.wrapping_add(j as u64),
                ..cfg.clone()
            };
            let (net, rep) = train_regression(
                m + 2,
                m,
                &inputs,
                &targets,
                &masks,
                &residual,
                &cfg_j,
                &mut |e, r| progress(j, e, r),
            )?;
            nets.push(net);
            report.get_or_insert(rep);
        }
        let report = report.ok_or("no ensemble member")?;
        let mut metadata = BTreeMap::new();
        metadata.insert("train_config".into(), cfg.describe());
        metadata.insert("train_states".into(), n.to_string());
        metadata.insert(
            "train_final_rmse".into(),
            format!("{:.6}", report.final_rmse),
        );
        Ok((
            AmortizedModel {
                nets,
                disagreement_max: None,
                feature_names: feature_names.to_vec(),
                actor_id,
                background_digest: background_digest(bg),
                train_min: lo,
                train_max: hi,
                margin: DEFAULT_MARGIN,
                metadata,
            },
            report,
        ))
    }

    /// Whether the normalized state `x` lies inside the trust region.
    pub fn trusts(&self, x: &[f64]) -> bool {
        x.iter()
            .zip(self.train_min.iter().zip(&self.train_max))
            .all(|(&v, (&lo, &hi))| v >= lo - self.margin && v <= hi + self.margin)
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let mut w = TensorWriter::new();
        for (j, net) in self.nets.iter().enumerate() {
            for (i, l) in net.layers.iter().enumerate() {
                w.f32(
                    &format!("net{j}.{i}.weight"),
                    &[l.n_out(), l.n_in()],
                    l.weight.transpose().as_slice(),
                );
                w.f32(&format!("net{j}.{i}.bias"), &[l.n_out()], l.bias.as_slice());
            }
        }
        let m = self.n_features();
        w.f64("train.min", &[m], &self.train_min);
        w.f64("train.max", &[m], &self.train_max);
        w.metadata = self.metadata.clone();
        let json = |v: &Vec<String>| serde_json::to_string(v).unwrap_or_default();
        w.metadata.insert("format".into(), FORMAT.into());
        w.metadata
            .insert("feature_names".into(), json(&self.feature_names));
        w.metadata.insert("actor_id".into(), self.actor_id.clone());
        w.metadata
            .insert("background_digest".into(), self.background_digest.clone());
        w.metadata.insert("margin".into(), self.margin.to_string());
        w.metadata
            .insert("members".into(), self.nets.len().to_string());
        w.metadata.insert(
            "disagreement_max".into(),
            self.disagreement_max
                .map_or_else(|| "none".to_string(), |v| v.to_string()),
        );
        w.metadata.insert(
            "activations".into(),
            json(
                &self
                    .nets
                    .first()
                    .map_or(&[][..], |n| &n.layers[..])
                    .iter()
                    .map(|l| l.activation.name().to_string())
                    .collect::<Vec<_>>(),
            ),
        );
        w.serialize().map_err(|e| e.to_string())
    }

    /// Parses and checks a file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        let r = TensorReader::parse(bytes).map_err(|e| e.to_string())?;
        let meta = &r.metadata;
        let get = |k: &str| {
            meta.get(k)
                .ok_or_else(|| format!("metadata key '{k}' is missing"))
        };
        let format = get("format")?;
        if format != FORMAT {
            return Err(format!("format '{format}', expected '{FORMAT}'"));
        }
        let feature_names: Vec<String> = serde_json::from_str(get("feature_names")?)
            .map_err(|e| format!("metadata 'feature_names': {e}"))?;
        let acts: Vec<String> = serde_json::from_str(get("activations")?)
            .map_err(|e| format!("metadata 'activations': {e}"))?;
        let margin: f64 = get("margin")?
            .parse()
            .map_err(|e| format!("metadata 'margin': {e}"))?;
        if !(margin.is_finite() && (0.0..=1.0).contains(&margin)) {
            return Err(format!(
                "metadata 'margin' = {margin}: must be within [0, 1]"
            ));
        }
        let m = feature_names.len();
        if m == 0 || acts.is_empty() || acts.len() > 16 {
            return Err(format!(
                "{m} features and {} layers: at least one of each (at most 16 layers)",
                acts.len()
            ));
        }
        let members: usize = get("members")?
            .parse()
            .map_err(|e| format!("metadata 'members': {e}"))?;
        if !(1..=16).contains(&members) {
            return Err(format!(
                "metadata 'members' = {members}: must be within 1..=16"
            ));
        }
        let disagreement_max = match get("disagreement_max")?.as_str() {
            "none" => None,
            v => {
                let d: f64 = v
                    .parse()
                    .map_err(|e| format!("metadata 'disagreement_max': {e}"))?;
                if !(d.is_finite() && d >= 0.0) {
                    return Err(format!("metadata 'disagreement_max' = {d}: must be ≥ 0"));
                }
                Some(d)
            }
        };
        let mut nets = Vec::with_capacity(members);
        let mut expected = vec!["train.max".to_string(), "train.min".to_string()];
        for j in 0..members {
            let mut layers = Vec::with_capacity(acts.len());
            let mut n_in = m + 2;
            for (i, a) in acts.iter().enumerate() {
                let activation = match a.as_str() {
                    "relu" => Activation::Relu,
                    "tanh" => Activation::Tanh,
                    "identity" => Activation::Identity,
                    other => return Err(format!("layer {i}: unknown activation '{other}'")),
                };
                let (wn, bn) = (format!("net{j}.{i}.weight"), format!("net{j}.{i}.bias"));
                let shape = r.shape(&wn).map_err(|e| e.to_string())?;
                let n_out = match shape.as_slice() {
                    [o, ii] if *ii == n_in && *o > 0 && *o <= 4096 => *o,
                    _ => {
                        return Err(format!(
                            "tensor '{wn}' has shape {shape:?}, expected [out ≤ 4096, {n_in}]"
                        ))
                    }
                };
                let (_, w) = r
                    .f32(&wn, Some(&[n_out, n_in]))
                    .map_err(|e| e.to_string())?;
                let (_, b) = r.f32(&bn, Some(&[n_out])).map_err(|e| e.to_string())?;
                if w.iter().chain(&b).any(|v| !v.is_finite()) {
                    return Err(format!("tensor '{wn}' or '{bn}' has a non-finite value"));
                }
                layers.push(Layer {
                    // Stored [out, in] row-major = nalgebra's column-major [in, out].
                    weight: nalgebra::DMatrix::from_vec(n_in, n_out, w).transpose(),
                    bias: nalgebra::DVector::from_vec(b),
                    activation,
                });
                expected.push(wn);
                expected.push(bn);
                n_in = n_out;
            }
            if n_in != m {
                return Err(format!("network {j} has {n_in} outputs for {m} features"));
            }
            nets.push(Mlp { layers });
        }
        expected.sort();
        if r.names() != expected {
            return Err(format!("tensors {:?}, expected {expected:?}", r.names()));
        }
        let (_, train_min) = r.f64("train.min", Some(&[m])).map_err(|e| e.to_string())?;
        let (_, train_max) = r.f64("train.max", Some(&[m])).map_err(|e| e.to_string())?;
        if train_min
            .iter()
            .zip(&train_max)
            .any(|(a, b)| !a.is_finite() || !b.is_finite() || a > b)
        {
            return Err("train.min/train.max: not a finite range per feature".into());
        }
        let mut metadata = meta.clone();
        for k in [
            "format",
            "feature_names",
            "actor_id",
            "background_digest",
            "margin",
            "activations",
            "members",
            "disagreement_max",
        ] {
            metadata.remove(k);
        }
        Ok(AmortizedModel {
            nets,
            disagreement_max,
            feature_names,
            actor_id: get("actor_id")?.clone(),
            background_digest: get("background_digest")?.clone(),
            train_min,
            train_max,
            margin,
            metadata,
        })
    }

    pub fn load(path: &std::path::Path) -> Result<Self, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn save(&self, path: &std::path::Path) -> Result<(), String> {
        let bytes = self.to_bytes()?;
        rlshap_nn::model::write_atomic(path, &bytes).map_err(|e| e.to_string())
    }
}

/// The amortized explainer of an actor `net` (computing in `T`) against `bg`.
pub struct AmortizedExplainer<T: Scalar> {
    actor: Mlp<T>,
    model: AmortizedModel,
    bg: BackgroundSet,
    base: f64,
    fallback: Option<ExactExplainer<MlpGame<T>>>,
    explained: AtomicU64,
    fallbacks: AtomicU64,
}

impl<T: Scalar> AmortizedExplainer<T> {
    /// Checks that `model` was trained for this actor (`actor_id`) and background.
    /// With `fallback`, states outside the trust region get exact values.
    pub fn new(
        actor: &Mlp<T>,
        actor_id: &str,
        bg: &BackgroundSet,
        model: AmortizedModel,
        fallback: bool,
    ) -> Result<Self, String> {
        check_mlp(actor).map_err(|e| e.to_string())?;
        let m = actor.n_inputs();
        if model.n_features() != m || bg.n_features() != m {
            return Err(format!(
                "the amortized model has {} features, the actor {m}, the background {}",
                model.n_features(),
                bg.n_features()
            ));
        }
        if model.actor_id != actor_id {
            return Err(format!(
                "the amortized model was trained for actor {}, not {actor_id}",
                model.actor_id
            ));
        }
        let digest = background_digest(bg);
        if model.background_digest != digest {
            return Err(format!(
                "the amortized model was trained against background {}, this background is {digest} (K = {})",
                model.background_digest,
                bg.len()
            ));
        }
        let fb = if fallback {
            Some(ExactExplainer::new(actor, bg).map_err(|e| e.to_string())?)
        } else {
            None
        };
        let base = base_value(actor, bg);
        Ok(AmortizedExplainer {
            actor: actor.clone(),
            model,
            bg: bg.clone(),
            base,
            fallback: fb,
            explained: AtomicU64::new(0),
            fallbacks: AtomicU64::new(0),
        })
    }

    /// States explained so far, and how many of them by the exact fallback.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.explained.load(Ordering::Relaxed),
            self.fallbacks.load(Ordering::Relaxed),
        )
    }

    pub fn model(&self) -> &AmortizedModel {
        &self.model
    }

    /// The ensemble's mean projected values at `x`, the members' disagreement (max over the
    /// features of max − min) and `f(x)`; no fallback.
    pub fn predict(&self, x: &[f64]) -> (Vec<f64>, f64, f64) {
        let m = self.actor.n_inputs();
        let (fx, input) = net_input(&self.actor, x);
        let players = varying_features(x, &self.bg);
        let each: Vec<Vec<f64>> = self
            .model
            .nets
            .iter()
            .map(|net| project(&net.forward(&input), &players, fx, self.base, m))
            .collect();
        let k = each.len().max(1) as f64;
        let mut phi = vec![0.0; m];
        let mut spread = 0.0f64;
        for i in 0..m {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for e in &each {
                phi[i] += e[i] / k;
                lo = lo.min(e[i]);
                hi = hi.max(e[i]);
            }
            if hi >= lo {
                spread = spread.max(hi - lo);
            }
        }
        (phi, spread, fx)
    }
}

/// `φ0 = Σ_b w_b f(b)`.
pub fn base_value<T: Scalar>(actor: &Mlp<T>, bg: &BackgroundSet) -> f64 {
    let rows: Vec<T> = bg.rows().iter().map(|&v| T::from_f64_lossy(v)).collect();
    actor
        .forward_batch(&rows, bg.len())
        .iter()
        .zip(bg.weights())
        .map(|(o, w)| o.to_f64() * w)
        .sum()
}

/// The actor's output `f(x)` and the network input `[x, f(x), z(x)/4]` (f32).
pub fn net_input<T: Scalar>(actor: &Mlp<T>, x: &[f64]) -> (f64, Vec<f32>) {
    let mut cur: Vec<T> = x.iter().map(|&v| T::from_f64_lossy(v)).collect();
    let n = actor.layers.len();
    for layer in &actor.layers[..n - 1] {
        let mut next = vec![T::zero(); layer.n_out()];
        layer.forward_into(&cur, 1, &mut next);
        cur = next;
    }
    let last = &actor.layers[n - 1];
    let mut z = last.bias[0];
    for (w, h) in last.weight.as_slice().iter().zip(&cur) {
        z += *w * *h;
    }
    let fx = last.activation.apply(z).to_f64();
    let mut input: Vec<f32> = x.iter().map(|&v| v as f32).collect();
    input.push(fx as f32);
    input.push((z.to_f64() / 4.0) as f32);
    (fx, input)
}

/// The network's prediction projected onto `Σφ = fx − base` over the players.
pub fn project(out: &[f32], players: &[usize], fx: f64, base: f64, m: usize) -> Vec<f64> {
    let mut phi = vec![0.0; m];
    if players.is_empty() {
        return phi;
    }
    let s: f64 = players.iter().map(|&i| f64::from(out[i])).sum();
    let shift = (fx - base - s) / players.len() as f64;
    for &i in players {
        phi[i] = f64::from(out[i]) + shift;
    }
    phi
}

impl<T: Scalar> Explainer for AmortizedExplainer<T> {
    fn n_features(&self) -> usize {
        self.actor.n_inputs()
    }

    fn base_value(&self) -> f64 {
        self.base
    }

    fn explain(&self, x: &[f64]) -> Result<Explanation, ShapError> {
        let m = self.actor.n_inputs();
        if x.len() != m {
            return Err(ShapError::FeatureCount {
                what: "the state",
                got: x.len(),
                want: m,
            });
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(ShapError::NonFinite {
                what: "state",
                row: 0,
                feature: i,
                value: x[i],
            });
        }
        self.explained.fetch_add(1, Ordering::Relaxed);
        let fallback = |this: &Self| -> Option<Result<Explanation, ShapError>> {
            this.fallback.as_ref().map(|fb| {
                this.fallbacks.fetch_add(1, Ordering::Relaxed);
                fb.explain(x)
            })
        };
        if !self.model.trusts(x) {
            if let Some(r) = fallback(self) {
                return r;
            }
        }
        let (phi, spread, fx) = self.predict(x);
        if self.model.disagreement_max.is_some_and(|d| spread > d) {
            if let Some(r) = fallback(self) {
                return r;
            }
        }
        Ok(Explanation {
            base_value: self.base,
            fx,
            phi,
        })
    }
}
