//! `rlshap explain`: SHAP values of the actor's action for every state of a CSV.

use crate::error::input;
use crate::io::{read, write_atomic};
use anyhow::{Context, Result};
use clap::Args;
use rlshap_fidelity::{build_amortized, compare, AmortizedModel};
use rlshap_nn::model::ActorModel;
use rlshap_shap::states::{parse_states_csv, FeatureColumn, StatesTable};
use rlshap_shap::{BackgroundSet, Explanation, Method, Options};
use rlshap_sim::Feature;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use rlshap_shap::Precision;

#[derive(Debug, Args)]
pub struct ExplainArgs {
    /// Actor model file: safetensors, or ONNX (`.onnx`, with the `rlshap.*` metadata or a
    /// sidecar `FILE.onnx.json`; see core/onnx). Input bounds must be sane: |bound| ≤ 1e6 and
    /// max − min ≥ 1e-3 per feature.
    #[arg(long, value_name = "MODEL")]
    pub model: PathBuf,
    /// States to explain: a CSV with the model's feature columns (raw values, simulator names,
    /// any order) or a rollout CSV (its obs_raw_* columns). Values must be finite and within
    /// f32 range (the actor's precision); a non-finite result is an error naming the row.
    #[arg(long, value_name = "FILE.csv")]
    pub states: PathBuf,
    /// The method (baseline: against the background's weighted mean; amortized: the network
    /// trained by `rlshap amortize`, see --amortized).
    #[arg(long, value_enum, default_value_t = Method::Exact)]
    pub method: Method,
    /// Also explain every state with METHOD (normally exact) on the same background and print
    /// the fidelity table of --method against it to standard error: per-feature mean/max
    /// |Δφ|, sign agreement, top-feature and rank agreement, the worst states.
    #[arg(long, value_enum, value_name = "METHOD")]
    pub compare: Option<Method>,
    /// With --compare: also write the table as JSON.
    #[arg(long, value_name = "FILE.json", requires = "compare")]
    pub compare_json: Option<PathBuf>,
    /// With --compare: how many of the worst states to list.
    #[arg(long, value_name = "N", default_value_t = 5, requires = "compare")]
    pub worst: usize,
    /// The amortized explainer's file [default: beside the model,
    /// `<model stem>.amortized.safetensors`]; it must have been built for this actor and
    /// background.
    #[arg(long, value_name = "FILE")]
    pub amortized: Option<PathBuf>,
    /// Background states, same formats (a features CSV may have a `weight` column).
    /// Default: the model file's stored background, else the explained states themselves.
    #[arg(long, value_name = "FILE.csv")]
    pub background: Option<PathBuf>,
    /// Summarize the background to K weighted k-means centroids.
    #[arg(long, value_name = "K", value_parser = at_least_one())]
    pub kmeans: Option<usize>,
    /// Kernel SHAP: coalitions evaluated per state [default: 2M + 2048, i.e. all for M ≤ 11].
    #[arg(long, value_name = "N", value_parser = at_least_one())]
    pub samples: Option<usize>,
    /// Seed of the k-means summary and of Kernel SHAP's sampling.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Arithmetic precision of the network evaluations.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// Worker threads [default: one per core].
    #[arg(long, value_name = "N", value_parser = at_least_one())]
    pub threads: Option<usize>,
    /// Output CSV, written atomically. Default: standard output.
    #[arg(long, short, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
}

/// A count flag that must be at least 1.
fn at_least_one() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..)
}

/// The names a model input may have in a CSV: its own, and the simulator's names for it.
fn columns(model: &ActorModel) -> Vec<FeatureColumn> {
    model
        .feature_names
        .iter()
        .map(|n| {
            let c = FeatureColumn::new(n.clone());
            match Feature::from_name(n) {
                Some(f) => c.with_alias(f.name()).with_alias(f.csv_name()),
                None => c,
            }
        })
        .collect()
}

fn read_states(path: &Path, cols: &[FeatureColumn]) -> Result<StatesTable> {
    let text = read(path)?;
    parse_states_csv(&text, cols).map_err(|e| input(format!("{}: {e}", path.display())))
}

fn normalized(model: &ActorModel, raw: &[f64]) -> Vec<f64> {
    let m = model.n_inputs();
    let mut out = vec![0.0; raw.len()];
    for (o, r) in out.chunks_exact_mut(m).zip(raw.chunks_exact(m)) {
        model.normalize(r, o);
    }
    out
}

pub fn run(a: ExplainArgs) -> Result<()> {
    // Check every input before computing anything (the flags' ranges are clap's).
    let method = a.method;
    let reference = a.compare;
    let model = rlshap_onnx::load_actor(&a.model).map_err(input)?;
    let m = model.n_inputs();
    if model.feature_names.len() != m {
        return Err(input(format!(
            "{}: the actor takes {m} inputs but the file names {} features",
            a.model.display(),
            model.feature_names.len()
        )));
    }
    let cols = columns(&model);
    let states = read_states(&a.states, &cols)?;
    let (bg_raw, bg_weights, bg_source) = match &a.background {
        Some(path) => {
            let t = read_states(path, &cols)?;
            (t.rows, t.weights, path.display().to_string())
        }
        None => match &model.background {
            Some(b) => (b.states.clone(), b.weights.clone(), "the model file".into()),
            None => (
                states.rows.clone(),
                states.weights.clone(),
                "the explained states".into(),
            ),
        },
    };
    let mut bg = BackgroundSet::new(m, normalized(&model, &bg_raw), bg_weights)
        .map_err(|e| input(format!("background from {bg_source}: {e}")))?;
    if let Some(k) = a.kmeans {
        let n = bg.len();
        bg = bg
            .kmeans(k, true, a.seed)
            .map_err(|e| input(format!("--kmeans {k}: {e}")))?;
        tracing::info!("background: {n} rows summarized to {} centroids", bg.len());
    }
    let xs = normalized(&model, &states.rows);
    // The actor computes in f32: a normalized input beyond its range is an input error.
    for (name, path, rows) in [
        ("states", a.states.display().to_string(), &xs),
        (
            "background",
            bg_source.clone(),
            &normalized(&model, &bg_raw),
        ),
    ] {
        if let Some(k) = rows
            .iter()
            .position(|x| !x.is_finite() || x.abs() > f64::from(f32::MAX))
        {
            return Err(input(format!(
                "{path}: {name} row {}, column '{}': normalized value {} cannot be represented in f32 (the actor's precision)",
                k / m + 1,
                model.feature_names.get(k % m).map_or("?", String::as_str),
                rows[k]
            )));
        }
    }
    let n = states.len();
    let threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    // Few states: spread each state's coalitions; many: one state per worker.
    let opts = Options {
        samples: a.samples,
        seed: a.seed,
        parallel_coalitions: n < threads,
    };
    let per_state = threads > 1 && n >= threads;
    let amortized = if method == Method::Amortized || reference == Some(Method::Amortized) {
        let path = a
            .amortized
            .clone()
            .unwrap_or_else(|| rlshap_fidelity::amortized_path(&a.model));
        Some(AmortizedModel::load(&path).map_err(input)?)
    } else {
        None
    };
    // Amortized: its trained file over the actor's dense layers; every other method through
    // rlshap-onnx, which also explains ONNX graphs that are not dense chains.
    let run_method = |method: Method| -> Result<(Vec<Explanation>, f64)> {
        let explainer = if let (Method::Amortized, Some(am)) = (method, &amortized) {
            build_amortized(&model, a.precision, &bg, am)
        } else {
            rlshap_onnx::build_explainer(method, &model, a.precision, &bg, &opts)
                .map_err(|e| e.to_string())
        }
        .map_err(|e| input(format!("{}: {e}", a.model.display())))?;
        let start = Instant::now();
        let ex =
            rlshap_shap::with_threads(Some(threads), || explainer.explain_many(&xs, per_state))
                .map_err(input)?
                .map_err(input)?;
        Ok((ex, start.elapsed().as_secs_f64()))
    };
    let (explanations, secs) = run_method(method)?;

    let csv = to_csv(&model.feature_names, &states, &explanations);
    if let Some((row, col, v)) = crate::io::first_non_finite(&csv) {
        return Err(input(format!(
            "{}: state row {row}: '{col}' of the {method} explanation is {v} (not finite); nothing written",
            a.states.display()
        )));
    }
    match &a.out {
        Some(path) => write_atomic(path, csv.as_bytes())?,
        None => {
            use std::io::Write;
            std::io::stdout()
                .write_all(csv.as_bytes())
                .context("writing to standard output")?;
        }
    }
    // Every value is finite here (checked above), so `max` cannot drop a NaN.
    let worst = explanations
        .iter()
        .map(|e| e.residual().abs())
        .fold(0.0, f64::max);
    eprintln!(
        "{n} states explained with {method} ({:?}, background K = {} from {bg_source}, {threads} threads) \
         in {:.3} s ({:.3} ms/state); max |residual| = {worst:.2e}",
        a.precision,
        bg.len(),
        secs,
        secs * 1e3 / n.max(1) as f64,
    );
    if let Some(reference) = reference {
        let (ref_ex, ref_secs) = run_method(reference)?;
        let table = compare(&model.feature_names, &ref_ex, &explanations, a.worst)
            .map_err(|e| input(format!("{}: {e}", a.states.display())))?;
        eprint!("{}", table.to_text(method.name(), reference.name()));
        eprintln!(
            "time per state: {method} {:.3} ms, {reference} {:.3} ms ({threads} threads)",
            secs * 1e3 / n.max(1) as f64,
            ref_secs * 1e3 / n.max(1) as f64
        );
        if let Some(path) = &a.compare_json {
            let mut v = serde_json::to_value(&table)?;
            if let Some(o) = v.as_object_mut() {
                o.insert("method".into(), method.name().into());
                o.insert("reference".into(), reference.name().into());
                o.insert("model_id".into(), model.model_id().into());
                o.insert("background_size".into(), bg.len().into());
                o.insert("ms_per_state".into(), (secs * 1e3 / n.max(1) as f64).into());
                o.insert(
                    "reference_ms_per_state".into(),
                    (ref_secs * 1e3 / n.max(1) as f64).into(),
                );
                o.insert("threads".into(), threads.into());
            }
            write_atomic(path, serde_json::to_string_pretty(&v)?.as_bytes())?;
        }
    }
    Ok(())
}

/// The output table: raw features, action, base value, SHAP values, residual.
pub(crate) fn to_csv(names: &[String], states: &StatesTable, ex: &[Explanation]) -> String {
    let mut s = String::new();
    let header: Vec<String> = names
        .iter()
        .cloned()
        .chain(["action".to_string(), "base_value".to_string()])
        .chain(names.iter().map(|n| format!("shap_{n}")))
        .chain(["residual".to_string()])
        .collect();
    s.push_str(&header.join(","));
    s.push('\n');
    for (i, e) in ex.iter().enumerate() {
        let row: Vec<String> = states
            .row(i)
            .iter()
            .chain([e.fx, e.base_value].iter())
            .chain(e.phi.iter())
            .chain([e.residual()].iter())
            .map(|v| v.to_string())
            .collect();
        let _ = writeln!(s, "{}", row.join(","));
    }
    s
}
