//! `rlshap reproduce-paper`: the paper's Figure 4 and Figure 5 with the paper's own agent.
//!
//! The notebook's loop (gym_longicontrol, `Jupyter/LongiControl_SHAP.ipynb`): the actor acts on
//! the current state, the logged state is the state after each step, and the whole logged
//! sequence is both the SHAP background and the explained set. Every logged state is explained
//! with DeepSHAP (the paper's method) and with exact interventional Shapley values; the
//! Figure-4 table compares both at log index 270 with the paper's numbers (the notebook's axis
//! labelled "Distance in m" is the log index, so the paper's "270 m" is that state).

use crate::commands::explain::to_csv;
use crate::commands::plot::{formats, plot_route, FormatArg, PlotOptions, XArg};
use crate::error::input;
use crate::io::write_atomic;
use anyhow::{Context, Result};
use clap::Args;
use rlshap_ddpg::eval::features_by_name;
use rlshap_nn::ActorModel;
use rlshap_plot::{Route, RouteStep, StateSelector, StepExplanation};
use rlshap_shap::states::{StatesFormat, StatesTable};
use rlshap_shap::Precision;
use rlshap_shap::{BackgroundSet, Explanation, Method, Options};
use rlshap_sim::{Env, EnvConfig, Feature, Track};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's Figure 4 (Sec. 5.2): the base value and three SHAP values at log index 270.
pub const PAPER_FIGURE_4: [(&str, f64); 4] = [
    ("base_value", 0.08),
    ("velocity", -0.78),
    ("prev_acceleration", 0.09),
    ("current_speed_limit", 1.45),
];
/// How close `deep` must come to each printed number (they have two decimals).
pub const TOLERANCE: f64 = 0.005;

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Actor model file [default: the paper authors' DDPG actor,
    /// models/paper_ddpg_actor.safetensors, embedded in the binary].
    #[arg(long, value_name = "MODEL")]
    pub model: Option<PathBuf>,
    /// Output directory: figure4.txt/json, states.csv (the logged states), shap_deep.csv,
    /// shap_exact.csv and the figures of each method in deep/ and exact/.
    #[arg(long, short, value_name = "DIR", default_value = "out/paper")]
    pub out: PathBuf,
    /// Log index (0-based) of the Figure-4 state and of the dashed line in Figure 5.
    #[arg(long, value_name = "N", default_value_t = 270)]
    pub index: usize,
    /// X axis of the figures (`step` is the log index, the paper's own axis).
    #[arg(long, value_enum, default_value = "step")]
    pub x: XArg,
    /// Precision of the exact explanation of the whole route (the Figure-4 state is
    /// explained in f64 as well).
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// Worker threads [default: one per core].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Image formats, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "png")]
    pub format: Vec<FormatArg>,
}

/// One logged state of the notebook's loop: the state after a step.
#[derive(Debug, Clone)]
struct Logged {
    time: f64,
    position: f64,
    velocity: f64,
    limit: f64,
    /// The model's inputs, raw, in the model's order.
    raw: Vec<f64>,
}

/// The drive: every logged state and the episode's totals.
#[derive(Debug, Serialize)]
struct DriveReport {
    steps: usize,
    finished: bool,
    #[serde(rename = "return")]
    ret: f64,
    energy_kwh: f64,
    distance_m: f64,
    travel_time_s: f64,
    /// Log indices where the current speed limit differs from the previous logged state's.
    limit_changes: Vec<usize>,
}

/// The notebook's loop on the `paper` route.
fn drive(model: &ActorModel, feats: &[Feature]) -> Result<(Vec<Logged>, DriveReport)> {
    let track = Track::preset("paper").map_err(input)?;
    let mut env = Env::fixed(track, EnvConfig::default());
    let mut obs = env.reset();
    let mut raw = vec![0.0; feats.len()];
    let mut log: Vec<Logged> = Vec::new();
    let mut ret = 0.0;
    loop {
        obs.select_raw(feats, &mut raw);
        let a = model.act(&raw);
        if !a.is_finite() {
            anyhow::bail!("the actor's action is {a} at step {}", log.len());
        }
        let s = env.step(a);
        ret += s.reward;
        s.obs.select_raw(feats, &mut raw);
        log.push(Logged {
            time: s.info.time,
            position: s.info.position,
            velocity: s.info.velocity,
            limit: s.obs.get(Feature::CurrentSpeedLimit),
            raw: raw.clone(),
        });
        obs = s.obs;
        if s.terminated || s.truncated {
            let st = env.state();
            let limit_changes = (1..log.len())
                .filter(|&i| log[i].limit != log[i - 1].limit)
                .collect();
            let report = DriveReport {
                steps: log.len(),
                finished: s.terminated,
                ret,
                energy_kwh: st.energy_kwh,
                distance_m: st.position,
                travel_time_s: st.time,
                limit_changes,
            };
            return Ok((log, report));
        }
    }
}

/// One method's answer at the Figure-4 state.
#[derive(Debug, Serialize)]
struct MethodRow {
    method: String,
    precision: String,
    base_value: f64,
    shap: BTreeMap<String, f64>,
    action: f64,
    /// `base + Σ SHAP − action`.
    residual: f64,
}

impl MethodRow {
    fn new(method: &str, precision: &str, names: &[String], e: &Explanation) -> Self {
        MethodRow {
            method: method.into(),
            precision: precision.into(),
            base_value: e.base_value,
            shap: names.iter().cloned().zip(e.phi.iter().copied()).collect(),
            action: e.fx,
            residual: e.residual(),
        }
    }

    fn get(&self, name: &str) -> f64 {
        if name == "base_value" {
            self.base_value
        } else {
            self.shap.get(name).copied().unwrap_or(f64::NAN)
        }
    }
}

/// Everything `figure4.json` holds.
#[derive(Debug, Serialize)]
struct Report {
    model_id: String,
    is_paper_actor: bool,
    index: usize,
    state: BTreeMap<String, f64>,
    paper: BTreeMap<String, f64>,
    deep: MethodRow,
    exact: MethodRow,
    /// `deep` within [`TOLERANCE`] of every paper number (only meaningful for the paper's actor).
    reproduced: bool,
    max_deviation_from_paper: f64,
    route: DriveReport,
    /// Whole route, every state against the whole logged background.
    timing: Timing,
}

#[derive(Debug, Serialize)]
struct Timing {
    threads: usize,
    background_rows: usize,
    explained_states: usize,
    /// Features varying somewhere in the states or the background (the exact enumeration's M).
    varying_features: usize,
    deep_s: f64,
    exact_precision: String,
    exact_s: f64,
    /// Rows through the network: 2^M coalitions × background rows × states.
    exact_forward_rows: f64,
}

const PAPER_ACTOR: &[u8] = include_bytes!("../../../models/paper_ddpg_actor.safetensors");

/// The model to drive, and whether it is the paper's actor (the embedded one, or a file
/// with the same weights).
fn load_model(path: Option<&Path>) -> Result<(ActorModel, bool)> {
    let paper = ActorModel::from_bytes(PAPER_ACTOR)
        .map_err(|e| anyhow::anyhow!("embedded paper_ddpg_actor.safetensors: {e}"))?;
    match path {
        None => Ok((paper, true)),
        Some(p) => {
            let m = rlshap_onnx::load_actor(p).map_err(input)?;
            let is_paper = m.model_id() == paper.model_id();
            Ok((m, is_paper))
        }
    }
}

pub fn run(a: ReproduceArgs) -> Result<()> {
    if a.threads == Some(0) {
        return Err(input("--threads 0: at least one thread is needed"));
    }
    let (model, is_paper) = load_model(a.model.as_deref())?;
    let src = a
        .model
        .as_ref()
        .map_or("the embedded paper actor".to_string(), |p| {
            p.display().to_string()
        });
    let feats = features_by_name(&model.feature_names).map_err(|e| input(format!("{src}: {e}")))?;
    let names = &model.feature_names;
    let m = model.n_inputs();

    let (log, route_report) = drive(&model, &feats)?;
    if a.index >= log.len() {
        return Err(input(format!(
            "--index {}: the route has {} logged states (0..{})",
            a.index,
            log.len(),
            log.len() - 1
        )));
    }
    eprintln!(
        "paper route: {} steps, finished {}, return {:.2}, energy {:.4} kWh; speed limit changes at log indices {:?}",
        route_report.steps,
        route_report.finished,
        route_report.ret,
        route_report.energy_kwh,
        route_report.limit_changes
    );

    // The notebook's background and explained set: the whole logged sequence.
    let raw: Vec<f64> = log.iter().flat_map(|l| l.raw.iter().copied()).collect();
    let mut xs = vec![0.0; raw.len()];
    for (r, x) in raw.chunks_exact(m).zip(xs.chunks_exact_mut(m)) {
        model.normalize(r, x);
    }
    let bg = BackgroundSet::new(m, xs.clone(), None).map_err(input)?;
    let threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let opts = Options::default();
    // Every explained state is a background row, so a feature is left out of the enumeration
    // exactly when it is constant over the whole log.
    let varying = rlshap_shap::varying_features(&xs[..m], &bg).len();

    let t = Instant::now();
    let deep = rlshap_shap::with_threads(Some(threads), || {
        rlshap_onnx::build_explainer(Method::Deep, &model, Precision::F32, &bg, &opts)
            .map_err(|e| input(format!("{src}: {e}")))?
            .explain_many(&xs, true)
            .map_err(input)
    })
    .map_err(input)??;
    let deep_s = t.elapsed().as_secs_f64();
    eprintln!(
        "deep: {} states in {deep_s:.2} s ({threads} threads)",
        deep.len()
    );

    let t = Instant::now();
    let exact = rlshap_shap::with_threads(Some(threads), || {
        rlshap_onnx::build_explainer(Method::Exact, &model, a.precision, &bg, &opts)
            .map_err(|e| input(format!("{src}: {e}")))?
            .explain_many(&xs, true)
            .map_err(input)
    })
    .map_err(input)??;
    let exact_s = t.elapsed().as_secs_f64();
    let rows = 2f64.powi(varying as i32) * (bg.len() * log.len()) as f64;
    eprintln!(
        "exact ({:?}): {} states × {} background rows, {varying} varying features ({:.1} M forward rows) in {exact_s:.2} s ({threads} threads)",
        a.precision,
        exact.len(),
        bg.len(),
        rows / 1e6
    );

    // The Figure-4 state: exact in f64 (additivity to ~1e-15), deep as the paper ran it (f32).
    let x = &xs[a.index * m..(a.index + 1) * m];
    let exact64 = rlshap_shap::with_threads(Some(threads), || {
        let o = Options {
            parallel_coalitions: true,
            ..Options::default()
        };
        rlshap_onnx::build_explainer(Method::Exact, &model, Precision::F64, &bg, &o)?.explain(x)
    })
    .map_err(input)?
    .map_err(input)?;
    let deep_row = MethodRow::new("deep", "f32", names, &deep[a.index]);
    let exact_row = MethodRow::new("exact", "f64", names, &exact64);
    let max_dev = PAPER_FIGURE_4
        .iter()
        .map(|&(n, want)| (deep_row.get(n) - want).abs())
        .fold(0.0, f64::max);
    let report = Report {
        model_id: model.model_id(),
        is_paper_actor: is_paper,
        index: a.index,
        state: names
            .iter()
            .cloned()
            .zip(log[a.index].raw.iter().copied())
            .collect(),
        paper: PAPER_FIGURE_4
            .iter()
            .map(|&(n, v)| (n.to_string(), v))
            .collect(),
        reproduced: max_dev <= TOLERANCE,
        max_deviation_from_paper: max_dev,
        deep: deep_row,
        exact: exact_row,
        route: route_report,
        timing: Timing {
            threads,
            background_rows: bg.len(),
            explained_states: log.len(),
            varying_features: varying,
            deep_s,
            exact_precision: format!("{:?}", a.precision).to_lowercase(),
            exact_s,
            exact_forward_rows: rows,
        },
    };
    let table = figure4_table(&report, names);

    // Files.
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let states = StatesTable {
        n_features: m,
        rows: raw,
        weights: None,
        format: StatesFormat::Features,
    };
    let mut states_csv = names.join(",") + "\n";
    for r in states.rows.chunks_exact(m) {
        let v: Vec<String> = r.iter().map(f64::to_string).collect();
        let _ = writeln!(states_csv, "{}", v.join(","));
    }
    let mut written = vec![
        write(&a.out, "states.csv", states_csv.as_bytes())?,
        write(
            &a.out,
            "shap_deep.csv",
            to_csv(names, &states, &deep).as_bytes(),
        )?,
        write(
            &a.out,
            "shap_exact.csv",
            to_csv(names, &states, &exact).as_bytes(),
        )?,
        write(&a.out, "figure4.txt", table.as_bytes())?,
        write(
            &a.out,
            "figure4.json",
            (serde_json::to_string_pretty(&report).context("figure4.json")? + "\n").as_bytes(),
        )?,
    ];
    let plot = PlotOptions {
        x_axis: a.x.into(),
        state: Some(StateSelector::Step(a.index as u32)),
        formats: formats(&a.format),
    };
    for (method, ex) in [("deep", &deep), ("exact", &exact)] {
        let route = to_route(&model, method, &log, ex);
        let w = plot_route(&route, &plot, &a.out.join(method))
            .with_context(|| format!("drawing the {method} figures"))?;
        written.extend(w.files);
    }

    print!("{table}");
    for f in &written {
        tracing::info!("wrote {}", f.display());
    }
    eprintln!(
        "{} files in {}: figure4.txt, deep/rl_shap.png and exact/rl_shap.png are the paper's Figures 4 and 5",
        written.len(),
        a.out.display()
    );
    Ok(())
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf> {
    let p = dir.join(name);
    write_atomic(&p, bytes)?;
    Ok(p)
}

/// The plot input: one step per logged state, numbered by log index.
fn to_route(model: &ActorModel, method: &str, log: &[Logged], ex: &[Explanation]) -> Route {
    let steps = log
        .iter()
        .zip(ex)
        .enumerate()
        .map(|(i, (l, e))| RouteStep {
            step: i as u32,
            time: l.time,
            position: l.position,
            velocity: l.velocity,
            speed_limit: l.limit,
            action: e.fx,
            explanation: Some(StepExplanation {
                base_value: e.base_value,
                model_output: e.fx,
                shap: e.phi.clone(),
                feature_values: l.raw.clone(),
            }),
        })
        .collect();
    Route {
        feature_names: model.feature_names.clone(),
        method: method.into(),
        model_id: model.model_id(),
        steps,
    }
}

/// The printed table: paper, deep, exact and their gap for the base value and every feature.
fn figure4_table(r: &Report, names: &[String]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Figure 4: SHAP values at log index {} (the paper's \"270 m\"), model {}",
        r.index, r.model_id
    );
    let _ = writeln!(
        s,
        "{:<22} {:>10} {:>8} {:>10} {:>10} {:>12}",
        "", "value", "paper", "deep", "exact", "exact-deep"
    );
    let paper = |n: &str| {
        r.paper
            .get(n)
            .map_or("".to_string(), |v| format!("{v:+.2}"))
    };
    let _ = writeln!(
        s,
        "{:<22} {:>10} {:>8} {:>+10.4} {:>+10.4} {:>+12.4}",
        "base_value",
        "",
        paper("base_value"),
        r.deep.base_value,
        r.exact.base_value,
        r.exact.base_value - r.deep.base_value
    );
    for n in names {
        let (d, e) = (r.deep.get(n), r.exact.get(n));
        let _ = writeln!(
            s,
            "{:<22} {:>10.4} {:>8} {:>+10.4} {:>+10.4} {:>+12.4}",
            n,
            r.state.get(n).copied().unwrap_or(f64::NAN),
            paper(n),
            d,
            e,
            e - d
        );
    }
    let sum = |m: &MethodRow| m.base_value + m.shap.values().sum::<f64>();
    let _ = writeln!(
        s,
        "{:<22} {:>10} {:>8} {:>+10.4} {:>+10.4}",
        "base + sum",
        "",
        "+1.00",
        sum(&r.deep),
        sum(&r.exact)
    );
    let _ = writeln!(
        s,
        "{:<22} {:>10} {:>8} {:>+10.4} {:>+10.4}",
        "action f(x)", "", "", r.deep.action, r.exact.action
    );
    let _ = writeln!(
        s,
        "{:<22} {:>10} {:>8} {:>10.1e} {:>10.1e}",
        "residual", "", "", r.deep.residual, r.exact.residual
    );
    let verdict = if !r.is_paper_actor {
        "not the paper's actor: the paper column is for reference only".to_string()
    } else if r.reproduced {
        format!(
            "reproduced: deep is within {TOLERANCE} of every number of the paper (max |Δ| = {:.4})",
            r.max_deviation_from_paper
        )
    } else {
        format!(
            "NOT reproduced: deep differs from the paper by up to {:.4} (tolerance {TOLERANCE})",
            r.max_deviation_from_paper
        )
    };
    let _ = writeln!(s, "{verdict}");
    let t = &r.timing;
    let _ = writeln!(
        s,
        "route: {} logged states, return {:.2}, energy {:.4} kWh, limit changes at {:?}; \
         exact ({}) over all states against all {} background rows: {:.1} s, deep: {:.2} s ({} threads)",
        r.route.steps,
        r.route.ret,
        r.route.energy_kwh,
        r.route.limit_changes,
        t.exact_precision,
        t.background_rows,
        t.exact_s,
        t.deep_s,
        t.threads
    );
    s
}
