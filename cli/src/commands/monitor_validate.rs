//! `rlshap monitor-validate`: the monitor's rules against actors that misbehave on purpose,
//! offline (core/sim drives, core/shap explains, core/monitor evaluates; no DDS).
//!
//! The faulty actors are made from the given actor (default: the shipped one), reproducibly:
//! - `flip-sign`: the output layer negated (tanh is odd: the action's sign flips) → `slow_and_braking`;
//! - `zero-preview`: the first layer's weights of the four preview inputs (future limits and
//!   distances) zeroed → `preview_ignored`;
//! - `negate-velocity`: the first layer's velocity column negated (it accelerates when fast)
//!   → `speeding_velocity_pushes_up`.
//!
//! Each must fire its rule on the paper route, and the actor itself no ERROR rule there; then
//! every rule's false-alarm rate for the actor over the 10 evaluation tracks (seed 2) and 20
//! more random tracks (seed 5, the held-out seed). Exit 1 when a check fails.

use crate::error::input;
use anyhow::{anyhow, Result};
use clap::Args;
use rlshap_monitor::{Background, Monitor, Record, RuleSet, Severity};
use rlshap_nn::ActorModel;
use rlshap_node::explain::{background, build, Method, Precision};
use rlshap_sim::{Env, EnvConfig, Feature, Track};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Actor model file; default: the shipped actor.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Rules file; default: the shipped rules.
    #[arg(long, value_name = "FILE")]
    pub rules: Option<PathBuf>,
    /// SHAP method (the demo explains with exact).
    #[arg(long, value_enum, default_value_t = Method::Exact)]
    pub method: Method,
    /// Random tracks beyond the 10 evaluation tracks (seed 2), drawn with --extra-seed.
    #[arg(long, default_value_t = 20)]
    pub extra_tracks: u32,
    /// Seed of the extra random tracks.
    #[arg(long, default_value_t = 5)]
    pub extra_seed: u64,
    /// Only the paper route (the faulty actors and the actor itself), no false-alarm runs.
    #[arg(long)]
    pub paper_only: bool,
    /// Write the faulty actors as model files into this folder (to run them live).
    #[arg(long, value_name = "DIR")]
    pub write_faulty: Option<PathBuf>,
    /// Write each paper-route run's per-step trace (features, action, SHAP, every rule's
    /// margin) as CSV into this folder.
    #[arg(long, value_name = "DIR")]
    pub trace: Option<PathBuf>,
    /// Only write the faulty actors (with --write-faulty), run nothing.
    #[arg(long, requires = "write_faulty")]
    pub write_only: bool,
    /// Worker threads (one track each at a time).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
}

/// The ways to break an actor, and the rule each must fire.
pub const FAULTS: [(&str, &str); 3] = [
    ("flip-sign", "slow_and_braking"),
    ("zero-preview", "preview_ignored"),
    ("negate-velocity", "speeding_velocity_pushes_up"),
];

/// A faulty copy of `model`.
pub fn faulty(model: &ActorModel, fault: &str) -> Result<ActorModel> {
    let mut m = model.clone();
    let col = |name: Feature| {
        m.feature_names
            .iter()
            .position(|n| n == name.name())
            .ok_or_else(|| anyhow!("the model has no {} input", name.name()))
    };
    let cols: Vec<usize> = match fault {
        "flip-sign" => Vec::new(),
        "zero-preview" => [
            Feature::FutureSpeedLimit1,
            Feature::FutureSpeedLimit2,
            Feature::FutureDistance1,
            Feature::FutureDistance2,
        ]
        .into_iter()
        .map(col)
        .collect::<Result<_>>()?,
        "negate-velocity" => vec![col(Feature::Velocity)?],
        other => return Err(input(format!("unknown fault '{other}'"))),
    };
    match fault {
        "flip-sign" => {
            let last = m
                .actor
                .layers
                .last_mut()
                .ok_or_else(|| anyhow!("the actor has no layers"))?;
            last.weight.iter_mut().for_each(|w| *w = -*w);
            last.bias.iter_mut().for_each(|b| *b = -*b);
        }
        _ => {
            let first = m
                .actor
                .layers
                .first_mut()
                .ok_or_else(|| anyhow!("the actor has no layers"))?;
            for c in cols {
                for w in first.weight.column_mut(c).iter_mut() {
                    *w = if fault == "zero-preview" { 0.0 } else { -*w };
                }
            }
        }
    }
    let base = model.metadata.get("name").map_or("actor", String::as_str);
    m.metadata
        .insert("name".into(), format!("{base}-faulty-{fault}"));
    Ok(m)
}

/// One episode on `track`: every state that gets a command is explained and evaluated.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub actor: String,
    pub track: String,
    pub steps: u64,
    pub finished: bool,
    /// Per rule: (id, severity, times fired, steps active).
    pub rules: Vec<(String, Severity, u64, u64)>,
}

fn drive(
    model: &ActorModel,
    bg_norm: &Background,
    rules: &RuleSet,
    method: Method,
    track: Track,
    label: &str,
    trace: Option<&std::path::Path>,
) -> Result<RunResult> {
    let feats =
        rlshap_ddpg::eval::features_by_name(&model.feature_names).map_err(|e| anyhow!(e))?;
    let bg = background(model, None)?;
    let ex = build(method, model, &bg, Precision::F32, 0, false)?;
    let mut mon = Monitor::new(rules, &model.feature_names, Some(bg_norm.clone()))
        .map_err(|e| input(e.to_string()))?;
    let mut env = Env::fixed(track, EnvConfig::default());
    let mut obs = env.reset();
    let n = feats.len();
    let (mut raw, mut x) = (vec![0.0; n], vec![0.0; n]);
    let mut power = 0.0;
    let mut step = 0u32;
    let mut csv = String::new();
    loop {
        obs.select_raw(&feats, &mut raw);
        model.normalize(&raw, &mut x);
        let action = model.act(&raw);
        let e = ex
            .explain(&x)
            .map_err(|e| anyhow!("{label}: step {step}: {e}"))?;
        let st = *env.state();
        let r = Record {
            episode: 0,
            step,
            time: 0.1 * f64::from(step),
            features: raw.clone(),
            normalized: x.clone(),
            shap: e.phi.clone(),
            base_value: e.base_value,
            model_output: e.fx,
            action,
            residual: e.residual(),
            status: None,
            position: st.position,
            acceleration: st.acceleration,
            jerk: st.jerk,
            power,
        };
        mon.step(&r).map_err(|e| anyhow!("{label}: {e}"))?;
        if trace.is_some() {
            let st = mon.status();
            if step == 0 {
                let mut h = vec!["step".to_string(), "action".into()];
                h.extend(model.feature_names.iter().cloned());
                h.extend(model.feature_names.iter().map(|f| format!("shap.{f}")));
                h.extend(st.iter().map(|s| s.id.clone()));
                csv += &(h.join(",") + "\n");
            }
            let mut row = vec![step.to_string(), format!("{action:.4}")];
            row.extend(raw.iter().map(|v| format!("{v:.3}")));
            row.extend(e.phi.iter().map(|v| format!("{v:.4}")));
            row.extend(
                st.iter()
                    .map(|s| s.margin.map_or("".into(), |m| format!("{m:.4}"))),
            );
            csv += &(row.join(",") + "\n");
        }
        let s = env.step(action);
        power = s.info.power_kw;
        obs = s.obs;
        step += 1;
        if s.terminated || s.truncated {
            if let Some(dir) = trace {
                std::fs::create_dir_all(dir).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
                let p = dir.join(format!("{}_{label}.csv", model.model_id()));
                std::fs::write(&p, &csv).map_err(|e| anyhow!("{}: {e}", p.display()))?;
            }
            return Ok(RunResult {
                actor: model.model_id(),
                track: label.to_string(),
                steps: mon.records(),
                finished: s.terminated,
                rules: mon
                    .status()
                    .into_iter()
                    .map(|s| (s.id, s.severity, s.stats.fired, s.stats.active_steps))
                    .collect(),
            });
        }
    }
}

#[derive(Debug, Serialize)]
struct FalseAlarm {
    rule: String,
    severity: Severity,
    /// Tracks on which the rule fired at least once.
    tracks_fired: usize,
    tracks: usize,
    /// Share of all evaluated steps the rule was active.
    active_share: f64,
    /// Fired events per 1000 steps.
    fired_per_1000_steps: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    model_id: String,
    method: String,
    paper_route: Vec<RunResult>,
    checks: Vec<(String, bool)>,
    false_alarms: Vec<FalseAlarm>,
    false_alarm_tracks: Vec<String>,
}

fn parallel(
    jobs: Vec<(ActorModel, Track, String)>,
    threads: usize,
    f: &(dyn Fn(&ActorModel, Track, &str) -> Result<RunResult> + Sync),
) -> Result<Vec<RunResult>> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<Result<RunResult>>>> =
        std::sync::Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some((m, t, l)) = jobs.get(i) else {
                    break;
                };
                let r = f(m, t.clone(), l);
                if let Ok(mut g) = results.lock() {
                    g[i] = Some(r);
                }
            });
        }
    });
    results
        .into_inner()
        .map_err(|_| anyhow!("a worker panicked"))?
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(anyhow!("a run did not finish"))))
        .collect()
}

pub fn run(a: ValidateArgs) -> Result<()> {
    let model = rlshap_node::model::load(a.model.as_deref())?;
    let known: Vec<String> = rlshap_sim::ALL_FEATURES
        .iter()
        .map(|f| f.name().to_string())
        .collect();
    let rules = match &a.rules {
        Some(p) => RuleSet::load(p, &known).map_err(input)?,
        None => RuleSet::builtin(&known).map_err(input)?,
    };
    let bg = background(&model, None)?;
    let bg_norm = Background::new(bg.n_features(), bg.rows().to_vec()).map_err(|e| anyhow!(e))?;
    let paper = Track::preset("paper").map_err(input)?;
    let mut actors = vec![model.clone()];
    for (fault, _) in FAULTS {
        let m = faulty(&model, fault)?;
        if let Some(dir) = &a.write_faulty {
            std::fs::create_dir_all(dir).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
            let p = dir.join(format!("faulty_{fault}.safetensors"));
            m.save(&p).map_err(|e| anyhow!("{e}"))?;
            eprintln!("wrote {}", p.display());
        }
        actors.push(m);
    }
    if a.write_only {
        return Ok(());
    }
    let trace = a.trace.as_deref();
    let f = |m: &ActorModel, t: Track, l: &str| drive(m, &bg_norm, &rules, a.method, t, l, trace);
    let jobs: Vec<(ActorModel, Track, String)> = actors
        .iter()
        .map(|m| (m.clone(), paper.clone(), "paper".to_string()))
        .collect();
    let paper_runs = parallel(jobs, a.threads, &f)?;
    let mut checks = Vec::new();
    let fired = |r: &RunResult, id: &str| r.rules.iter().any(|(rid, _, n, _)| rid == id && *n > 0);
    let errors: Vec<String> = paper_runs[0]
        .rules
        .iter()
        .filter(|(_, s, n, _)| *s == Severity::Error && *n > 0)
        .map(|(id, ..)| id.clone())
        .collect();
    checks.push((
        format!(
            "{} fires no ERROR rule on the paper route{}",
            model.model_id(),
            if errors.is_empty() {
                String::new()
            } else {
                format!(" (fired: {})", errors.join(", "))
            }
        ),
        errors.is_empty(),
    ));
    for ((fault, rule), r) in FAULTS.iter().zip(&paper_runs[1..]) {
        checks.push((
            format!("{fault} actor {} fires {rule} on the paper route", r.actor),
            fired(r, rule),
        ));
    }
    // False alarms of the actor itself.
    let mut false_runs = Vec::new();
    let mut labels = Vec::new();
    if !a.paper_only {
        let mut jobs = Vec::new();
        for (seed, n) in [(2u64, 10u32), (a.extra_seed, a.extra_tracks)] {
            let mut env = Env::random(seed, EnvConfig::default());
            for k in 0..n {
                env.reset();
                let label = format!("seed{seed}#{k}");
                labels.push(label.clone());
                jobs.push((model.clone(), env.track().clone(), label));
            }
        }
        false_runs = parallel(jobs, a.threads, &f)?;
    }
    let total_steps: u64 = false_runs.iter().map(|r| r.steps).sum();
    let false_alarms: Vec<FalseAlarm> = paper_runs[0]
        .rules
        .iter()
        .enumerate()
        .map(|(i, (id, sev, _, _))| {
            let fired_runs = false_runs.iter().filter(|r| r.rules[i].2 > 0).count();
            let active: u64 = false_runs.iter().map(|r| r.rules[i].3).sum();
            let fires: u64 = false_runs.iter().map(|r| r.rules[i].2).sum();
            FalseAlarm {
                rule: id.clone(),
                severity: *sev,
                tracks_fired: fired_runs,
                tracks: false_runs.len(),
                active_share: active as f64 / total_steps.max(1) as f64,
                fired_per_1000_steps: 1000.0 * fires as f64 / total_steps.max(1) as f64,
            }
        })
        .collect();
    let report = Report {
        model_id: model.model_id(),
        method: a.method.name().to_string(),
        paper_route: paper_runs,
        checks,
        false_alarms,
        false_alarm_tracks: labels,
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    let failed: Vec<&str> = report
        .checks
        .iter()
        .filter(|(_, ok)| !ok)
        .map(|(c, _)| c.as_str())
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(anyhow!("checks failed: {}", failed.join("; ")))
    }
}

fn print_report(r: &Report) {
    println!(
        "explanation monitor validation: {} ({} SHAP)",
        r.model_id, r.method
    );
    println!("\npaper route: rules fired (times fired / steps active)");
    for run in &r.paper_route {
        let fired: Vec<String> = run
            .rules
            .iter()
            .filter(|(_, _, n, _)| *n > 0)
            .map(|(id, s, n, act)| format!("{id} [{s}] {n}/{act}"))
            .collect();
        println!(
            "  {:<44} {:>5} steps{}: {}",
            run.actor,
            run.steps,
            if run.finished { "" } else { " (not finished)" },
            if fired.is_empty() {
                "none".to_string()
            } else {
                fired.join(", ")
            }
        );
    }
    println!("\nchecks:");
    for (c, ok) in &r.checks {
        println!("  [{}] {c}", if *ok { "ok" } else { "FAILED" });
    }
    if let Some(f) = r.false_alarms.first() {
        if f.tracks > 0 {
            println!(
                "\nfalse alarms of {} over {} random tracks (10 × seed 2, then the extra seed):",
                r.model_id, f.tracks
            );
            println!(
                "  {:<36} {:<5} {:>14} {:>13} {:>16}",
                "rule", "sev", "tracks fired", "steps active", "fired/1000 steps"
            );
            for f in &r.false_alarms {
                println!(
                    "  {:<36} {:<5} {:>9} / {:<3} {:>12.2}% {:>16.2}",
                    f.rule,
                    f.severity.name(),
                    f.tracks_fired,
                    f.tracks,
                    100.0 * f.active_share,
                    f.fired_per_1000_steps
                );
            }
        }
    }
}
