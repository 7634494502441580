//! The paper-reproduction workload: every logged state of the paper route (844) explained with
//! exact Shapley values against the whole logged sequence as background (844 rows), with the
//! paper authors' 8-input actor. Two of the 8 features (`future_distance_2`, `energy_factor`)
//! never vary, so the enumeration has 2^6 coalitions: 64 × 844 × 844 ≈ 45.6 M forward rows.
//!
//! `cargo bench -p rlshap-shap --bench paper_route` (a bench binary: one timed run of each
//! configuration, minutes in all; `-- --quick` explains every 8th state). Reports the wall
//! time of the whole route on all cores (the figure of issue #8) and, on every 4th state, the
//! one-thread and f64 runs with their ratios to it.

use rlshap_nn::model::ActorModel;
use rlshap_shap::states::{parse_states_csv, FeatureColumn};
use rlshap_shap::{varying_features, BackgroundSet, ExactExplainer, Explainer};
use std::path::Path;
use std::time::Instant;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = ActorModel::load(&root.join("models/paper_ddpg_actor.safetensors"))
        .expect("models/paper_ddpg_actor.safetensors");
    let cols: Vec<FeatureColumn> = model.feature_names.iter().map(FeatureColumn::new).collect();
    let text = std::fs::read_to_string(root.join("models/paper_route_states.csv"))
        .expect("models/paper_route_states.csv");
    let table = parse_states_csv(&text, &cols).expect("states CSV");
    let m = model.n_inputs();
    let mut xs = vec![0.0; table.rows.len()];
    for (r, x) in table.rows.chunks_exact(m).zip(xs.chunks_exact_mut(m)) {
        model.normalize(r, x);
    }
    let bg = BackgroundSet::new(m, xs.clone(), None).expect("background");
    let n = xs.len() / m;
    let varying = varying_features(&xs[..m], &bg).len();
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    println!(
        "paper route: {n} states, background {} rows, {m} features ({varying} varying), {cores} cores",
        bg.len()
    );
    let every =
        |k: usize| -> Vec<f64> { xs.chunks_exact(m).step_by(k).flatten().copied().collect() };

    let exact32 = ExactExplainer::new(&model.actor, &bg).expect("exact f32");
    let exact64 = ExactExplainer::new(&model.actor.cast::<f64>(), &bg).expect("exact f64");
    let run = |label: &str, e: &dyn Explainer, states: &[f64], threads: usize| -> f64 {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        let t = Instant::now();
        let out = pool
            .install(|| e.explain_many(states, threads > 1))
            .expect("explain");
        let secs = t.elapsed().as_secs_f64();
        let k = out.len();
        let worst = out.iter().map(|x| x.residual().abs()).fold(0.0, f64::max);
        let rows = 2f64.powi(varying as i32) * (bg.len() * k) as f64;
        println!(
            "{label:<28} {k:>4} states {secs:>8.2} s  {:>7.2} ms/state  {:>6.2} M rows/s  max |residual| {worst:.1e}",
            secs * 1e3 / k as f64,
            rows / secs / 1e6
        );
        secs / k as f64
    };

    let head = if quick { every(8) } else { xs.clone() };
    let all = run(
        &format!("exact f32, {cores} threads, route"),
        &exact32,
        &head,
        cores,
    );
    if !quick {
        println!(
            "=> whole route (844 × 844) on {cores} cores: {:.1} s",
            all * n as f64
        );
    }
    let sub = every(4);
    let par = run(
        &format!("exact f32, {cores} threads, 1/4"),
        &exact32,
        &sub,
        cores,
    );
    let one = run("exact f32, 1 thread, 1/4", &exact32, &sub, 1);
    let f64p = run(
        &format!("exact f64, {cores} threads, 1/4"),
        &exact64,
        &sub,
        cores,
    );
    println!(
        "ratios: 1 thread / {cores} threads = {:.2}, f64 / f32 = {:.2}",
        one / par,
        f64p / par
    );
}
