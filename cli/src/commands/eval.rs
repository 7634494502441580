//! `rlshap eval`: the original project's evaluation protocol (environment seeded with 2, 10
//! consecutive random-track episodes, deterministic actor), or one episode on a preset route.

use crate::error::input;
use anyhow::Result;
use clap::Args;
use rlshap_ddpg::eval::features_by_name;
use rlshap_ddpg::{evaluate_random, evaluate_track, EvalReport};
use rlshap_sim::{Observation, Preset};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Actor model file (safetensors: the rlshap format or the paper's actor; or ONNX). Input bounds
    /// must be sane: |bound| ≤ 1e6 and max − min ≥ 1e-3 per feature.
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// Consecutive random-track episodes.
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub episodes: u32,
    /// Seed of the random-track environment (the original protocol uses 2).
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub seed: u64,
    /// Instead: one episode on a fixed route (`paper`: 50/120/40/50 km/h, `original`:
    /// 50/80/40/50 km/h).
    #[arg(long, value_enum, conflicts_with_all = ["episodes", "seed"])]
    pub preset: Option<Preset>,
    /// Print one JSON object as the last line (machine-readable) instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: EvalArgs) -> Result<()> {
    let model = rlshap_onnx::load_actor(&a.model).map_err(input)?;
    let feats = features_by_name(&model.feature_names)
        .map_err(|e| input(format!("{}: {e}", a.model.display())))?;
    if a.episodes == 0 {
        return Err(input("--episodes must be at least 1"));
    }
    let mut raw = vec![0.0; feats.len()];
    // The first non-finite action and its input (a model that cannot act is an error).
    let mut bad: Option<(usize, Vec<f64>, f64)> = None;
    let mut calls = 0usize;
    let mut policy = |obs: &Observation| {
        obs.select_raw(&feats, &mut raw);
        calls += 1;
        let a = model.act(&raw);
        if !a.is_finite() && bad.is_none() {
            bad = Some((calls, raw.clone(), a));
        }
        a
    };
    let (report, protocol) = match &a.preset {
        Some(name) => {
            let track = name.track().map_err(input)?;
            (
                evaluate_track(track, &mut policy),
                format!("preset route '{name}', one episode, deterministic actor"),
            )
        }
        None => (
            evaluate_random(a.seed, a.episodes, &mut policy),
            format!(
                "random tracks, env seed {}, {} consecutive episodes, deterministic actor",
                a.seed, a.episodes
            ),
        ),
    };
    if let Some((step, x, act)) = bad {
        return Err(input(format!(
            "{}: the actor's action is {act} at step {step} (input {x:?})",
            a.model.display()
        )));
    }
    let json = serde_json::to_value(&report)?;
    if has_non_finite(&json) || report.mean_return.is_nan() {
        return Err(input(format!(
            "{}: the evaluation has a non-finite result: {json}",
            a.model.display()
        )));
    }
    if a.json {
        let mut v = json;
        if let Some(o) = v.as_object_mut() {
            o.insert("model".into(), a.model.display().to_string().into());
            o.insert("model_id".into(), model.model_id().into());
            o.insert("protocol".into(), protocol.into());
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print_table(&model.model_id(), &protocol, &report);
    }
    Ok(())
}

fn print_table(id: &str, protocol: &str, r: &EvalReport) {
    println!("model {id}: {protocol}");
    println!(
        "{:>4} {:>10} {:>6} {:>9} {:>10} {:>9} {:>9} {:>11} {:>11}",
        "ep",
        "return",
        "steps",
        "finished",
        "time [s]",
        "kWh",
        "kWh/km",
        "over limit",
        "|jerk| m/s³"
    );
    for (i, e) in r.episodes.iter().enumerate() {
        println!(
            "{:>4} {:>10.2} {:>6} {:>9} {:>10.1} {:>9.4} {:>9.4} {:>10.2}% {:>11.3}",
            i,
            e.ret,
            e.steps,
            if e.finished { "yes" } else { "no" },
            e.travel_time_s,
            e.energy_kwh,
            e.energy_kwh_per_km,
            100.0 * e.over_limit_share,
            e.mean_abs_jerk
        );
    }
    println!(
        "{:>4} {:>10.2} {:>6.0} {:>8.0}% {:>10.1} {:>9.4} {:>9.4} {:>10.2}% {:>11.3}",
        "mean",
        r.mean_return,
        r.mean_steps,
        100.0 * r.finished_share,
        r.mean_travel_time_s,
        r.mean_energy_kwh,
        r.mean_energy_kwh_per_km,
        100.0 * r.mean_over_limit_share,
        r.mean_abs_jerk
    );
}

/// Whether a JSON value holds a number that is not finite (serde_json writes those as null).
fn has_non_finite(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Null => true,
        serde_json::Value::Number(n) => n.as_f64().is_some_and(|f| !f.is_finite()),
        serde_json::Value::Array(a) => a.iter().any(has_non_finite),
        serde_json::Value::Object(o) => o.values().any(has_non_finite),
        _ => false,
    }
}
