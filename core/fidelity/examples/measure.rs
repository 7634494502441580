//! Measurement driver for issue #20: exact SHAP values of an actor on a state set (cached under
//! `out/fidelity/`), and the other methods' distance from them.
//!
//! `cargo run --release -p rlshap-fidelity --example measure -- shipped|paper route|tracks:SEED:EPISODES:EVERY`

use rlshap_fidelity::collect;
use rlshap_nn::ActorModel;
use rlshap_shap::states::{parse_states_csv, FeatureColumn};
use rlshap_shap::{
    build_actor_explainer, with_threads, BackgroundSet, Explainer, Explanation, Method, Options,
    Precision,
};
use rlshap_sim::Track;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
}

fn normalized(model: &ActorModel, raw: &[f64]) -> Vec<f64> {
    let m = model.n_inputs();
    let mut out = vec![0.0; raw.len()];
    for (o, r) in out.chunks_exact_mut(m).zip(raw.chunks_exact(m)) {
        model.normalize(r, o);
    }
    out
}

fn read_csv(model: &ActorModel, p: &Path) -> Vec<f64> {
    let cols: Vec<FeatureColumn> = model.feature_names.iter().map(FeatureColumn::new).collect();
    parse_states_csv(&std::fs::read_to_string(p).expect("csv"), &cols)
        .expect("parse")
        .rows
}

pub fn setup(actor: &str) -> (ActorModel, BackgroundSet) {
    match actor {
        "shipped" => {
            let model = ActorModel::load(&repo("models/ddpg_longicontrol.safetensors")).expect("m");
            let b = model.background.clone().expect("bg");
            let bg = BackgroundSet::new(model.n_inputs(), normalized(&model, &b.states), b.weights)
                .expect("bg");
            (model, bg)
        }
        "paper" => {
            let model = ActorModel::load(&repo("models/paper_ddpg_actor.safetensors")).expect("m");
            let raw = read_csv(&model, &repo("models/paper_route_states.csv"));
            let bg =
                BackgroundSet::new(model.n_inputs(), normalized(&model, &raw), None).expect("bg");
            (model, bg)
        }
        _ => panic!("actor shipped|paper"),
    }
}

pub fn states(actor: &str, model: &ActorModel, set: &str) -> Vec<f64> {
    let raw = if set == "route" {
        if actor == "paper" {
            read_csv(model, &repo("models/paper_route_states.csv"))
        } else {
            collect::fixed_track(model, Track::preset("paper").expect("p"), 1).expect("s")
        }
    } else {
        let (kind, rest) = set
            .split_once(':')
            .expect("tracks:|wide:SEED:EPISODES:EVERY");
        let p: Vec<u64> = rest
            .split(':')
            .map(|v| v.parse().expect("number"))
            .collect();
        match kind {
            "tracks" => collect::random_tracks(model, p[0], p[1] as u32, p[2] as usize).expect("s"),
            "wide" => collect::wide_tracks(model, p[0], p[1] as u32, p[2] as usize).expect("s"),
            _ => panic!("set {set}"),
        }
    };
    normalized(model, &raw)
}

fn cache_path(actor: &str, set: &str) -> PathBuf {
    repo(&format!(
        "out/fidelity/{actor}_{}_exact.bin",
        set.replace(':', "_")
    ))
}

pub fn exact_cached(
    actor: &str,
    set: &str,
    model: &ActorModel,
    bg: &BackgroundSet,
    xs: &[f64],
) -> Vec<Explanation> {
    let m = model.n_inputs();
    let p = cache_path(actor, set);
    if let Ok(bytes) = std::fs::read(&p) {
        let v: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8")))
            .collect();
        if v.len() == xs.len() / m * (m + 2) {
            return v
                .chunks_exact(m + 2)
                .map(|c| Explanation {
                    base_value: c[0],
                    fx: c[1],
                    phi: c[2..].to_vec(),
                })
                .collect();
        }
    }
    let t = Instant::now();
    let ex = with_threads(None, || {
        build_actor_explainer(
            Method::Exact,
            &model.actor,
            if set == "route" {
                Precision::F64
            } else {
                Precision::F32
            },
            bg,
            &Options::default(),
        )
        .expect("e")
        .explain_many(xs, true)
    })
    .expect("pool")
    .expect("exact");
    eprintln!(
        "exact: {} states in {:.1} s (2 threads)",
        ex.len(),
        t.elapsed().as_secs_f64()
    );
    let mut bytes = Vec::new();
    for e in &ex {
        for v in [e.base_value, e.fx].iter().chain(&e.phi) {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::create_dir_all(p.parent().expect("dir")).expect("mkdir");
    std::fs::write(&p, bytes).expect("write");
    ex
}

fn timed(
    name: &str,
    method: Method,
    model: &ActorModel,
    bg: &BackgroundSet,
    xs: &[f64],
    opts: &Options,
) -> (Vec<Explanation>, f64) {
    let m = model.n_inputs();
    let t = Instant::now();
    let ex = with_threads(Some(1), || {
        build_actor_explainer(method, &model.actor, Precision::F64, bg, opts)
            .expect("e")
            .explain_many(xs, false)
    })
    .expect("pool")
    .expect(name);
    let ms = t.elapsed().as_secs_f64() * 1e3 / (xs.len() / m) as f64;
    (ex, ms)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let actor = args.get(1).map_or("shipped", String::as_str);
    let set = args.get(2).map_or("route", String::as_str);
    let only_exact = args.iter().any(|a| a == "--exact-only");
    if set == "train" {
        return train(actor, &args[3..]);
    }
    if set == "eval" {
        let (model, bg) = setup(actor);
        let am = rlshap_fidelity::AmortizedModel::load(Path::new(&args[3])).expect("file");
        evaluate(actor, &model, &bg, am, &args[4]);
        return;
    }
    if set == "indicator" {
        return indicator(actor, &args[3], &args[4]);
    }
    let (model, bg) = setup(actor);
    let xs = states(actor, &model, set);
    let m = model.n_inputs();
    eprintln!("{actor} {set}: {} states, K = {}", xs.len() / m, bg.len());
    let exact = exact_cached(actor, set, &model, &bg, &xs);
    if only_exact {
        return;
    }
    let names = model.feature_names.clone();
    let mean_ref: f64 = exact
        .iter()
        .flat_map(|e| e.phi.iter())
        .map(|v| v.abs())
        .sum::<f64>()
        / (exact.len() * m) as f64;
    println!(
        "{actor} {set}: {} states, mean |φ_exact| {mean_ref:.4}",
        exact.len()
    );
    let mut rows = Vec::new();
    let (deep, ms) = timed("deep", Method::Deep, &model, &bg, &xs, &Options::default());
    rows.push(("deep".to_string(), deep.clone(), ms));
    let deep_only = args.iter().any(|a| a == "--deep-only");
    for k in [20usize, 10].into_iter().filter(|_| !deep_only) {
        let bk = bg.kmeans(k, true, 0).expect("km");
        let (e, ms) = timed("km", Method::Exact, &model, &bk, &xs, &Options::default());
        rows.push((format!("exact k-means {k}"), e, ms));
    }
    if !deep_only {
        let (kern, ms) = timed(
            "kernel",
            Method::Kernel,
            &model,
            &bg,
            &xs,
            &Options {
                samples: Some(32),
                ..Options::default()
            },
        );
        rows.push(("kernel 32".into(), kern, ms));
    }
    for (name, e, ms) in &rows {
        let f = rlshap_fidelity::compare(&names, &exact, e, 3).expect("cmp");
        println!(
            "| {name} | {ms:.3} ms | {:.4} | {:.3} | top1 {:.1} % | sign {:.1} % |",
            f.mean_abs_diff,
            f.max_abs_diff,
            100.0 * f.top1_agreement,
            100.0 * f.sign_agreement
        );
    }
    // Indicator candidates for deep.
    let truth: Vec<f64> = deep
        .iter()
        .zip(&exact)
        .map(|(d, e)| {
            d.phi
                .iter()
                .zip(&e.phi)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    let cands: Vec<(&str, Vec<f64>)> = vec![
        (
            "cancelled mass Σ|φ| − |Σφ|",
            deep.iter()
                .map(|d| {
                    d.phi.iter().map(|v| v.abs()).sum::<f64>() - d.phi.iter().sum::<f64>().abs()
                })
                .collect(),
        ),
        (
            "max |φ|",
            deep.iter()
                .map(|d| d.phi.iter().map(|v| v.abs()).fold(0.0, f64::max))
                .collect(),
        ),
        (
            "Σ|φ| / max(|f−base|, 0.05)",
            deep.iter()
                .map(|d| {
                    d.phi.iter().map(|v| v.abs()).sum::<f64>()
                        / (d.fx - d.base_value).abs().max(0.05)
                })
                .collect(),
        ),
    ];
    let big = truth.iter().filter(|&&t| t > 0.5).count();
    let small = truth.iter().filter(|&&t| t < 0.05).count();
    println!("deep max|Δφ| > 0.5: {big} states; < 0.05: {small} states");
    for (name, v) in &cands {
        for thr in [0.1, 0.15, 0.2, 0.25, 0.3, 0.5, 1.0] {
            let hit = truth
                .iter()
                .zip(v)
                .filter(|(t, c)| **t > 0.5 && **c > thr)
                .count();
            let fa = truth
                .iter()
                .zip(v)
                .filter(|(t, c)| **t < 0.05 && **c > thr)
                .count();
            println!(
                "  {name} > {thr}: hits {hit}/{big} ({:.1} %), false {fa}/{small} ({:.1} %)",
                100.0 * hit as f64 / big.max(1) as f64,
                100.0 * fa as f64 / small.max(1) as f64
            );
        }
    }
    if actor == "shipped" && set == "route" && exact.len() > 342 {
        println!(
            "state 342 deep {:?}\n          exact {:?}",
            deep[342].phi, exact[342].phi
        );
    }
}

/// `measure ACTOR train TRAINSETS TESTSETS EPOCHS HIDDEN ACT SEED` (sets comma-separated).
fn train(actor: &str, a: &[String]) {
    use rlshap_fidelity::{AmortizedModel, TrainConfig, TrainingSet};
    let (model, bg) = setup(actor);
    let mut data = TrainingSet {
        states: vec![],
        exact: vec![],
    };
    for set in a[0].split(',') {
        // `kmK/SET`: targets against a K-centroid k-means summary of the background.
        let (set, km) = match set.split_once('/') {
            Some((k, rest)) => (
                rest,
                Some(k.trim_start_matches("km").parse::<usize>().expect("kmK")),
            ),
            None => (set, None),
        };
        let xs = states(actor, &model, set);
        let ex = match km {
            None => exact_cached(actor, set, &model, &bg, &xs),
            Some(k) => {
                let bk = bg.kmeans(k, true, 0).expect("km");
                let tag = format!("{set}_km{k}");
                exact_cached(actor, &tag, &model, &bk, &xs)
            }
        };
        eprintln!("train set {set}: {} states", ex.len());
        data.states.extend(xs);
        data.exact.extend(ex);
    }
    let cfg = TrainConfig {
        epochs: a[2].parse().expect("epochs"),
        hidden: a[3].split('x').map(|v| v.parse().expect("h")).collect(),
        activation: if a[4] == "relu" {
            rlshap_nn::Activation::Relu
        } else {
            rlshap_nn::Activation::Tanh
        },
        seed: a[5].parse().expect("seed"),
        lr: a.get(6).map_or(2e-3, |v| v.parse().expect("lr")),
        batch: a.get(7).map_or(128, |v| v.parse().expect("batch")),
        ..TrainConfig::default()
    };
    let members: usize = a.get(8).map_or(2, |v| v.parse().expect("members"));
    let t = Instant::now();
    let (am, rep) = AmortizedModel::train(&model, &bg, &data, &cfg, members, &mut |j, e, r| {
        if e % 50 == 0 {
            eprintln!("member {j} epoch {e}: rmse {r:.5}");
        }
    })
    .expect("train");
    eprintln!(
        "trained in {:.1} s, final rmse {:.5}",
        t.elapsed().as_secs_f64(),
        rep.final_rmse
    );
    let path = repo(&format!("out/fidelity/{actor}.amortized.safetensors"));
    am.save(&path).expect("save");
    let am = AmortizedModel::load(&path).expect("load");
    evaluate(actor, &model, &bg, am, &a[1]);
}

fn evaluate(
    actor: &str,
    model: &ActorModel,
    bg: &BackgroundSet,
    am: rlshap_fidelity::AmortizedModel,
    sets: &str,
) {
    use rlshap_fidelity::AmortizedExplainer;
    let m = model.n_inputs();
    let (model, bg) = (model.clone(), bg.clone());
    let ex = AmortizedExplainer::new(&model.actor, &model.model_id(), &bg, am.clone(), true)
        .expect("ex");
    let exact_ex = rlshap_shap::ExactExplainer::new(&model.actor, &bg).expect("exact");
    for set in sets.split(',') {
        let xs = states(actor, &model, set);
        let exact = exact_cached(actor, set, &model, &bg, &xs);
        let t = Instant::now();
        let got = with_threads(Some(1), || ex.explain_many(&xs, false))
            .expect("p")
            .expect("am");
        let ms = t.elapsed().as_secs_f64() * 1e3 / (xs.len() / m) as f64;
        let sample: Vec<f64> = xs
            .chunks_exact(m)
            .step_by((xs.len() / m / 40).max(1))
            .flatten()
            .copied()
            .collect();
        let t = Instant::now();
        let _ = with_threads(Some(1), || exact_ex.explain_many(&sample, false));
        let exact_ms = t.elapsed().as_secs_f64() * 1e3 / (sample.len() / m) as f64;
        let preds: Vec<(Vec<f64>, f64)> = xs
            .chunks_exact(m)
            .map(|x| {
                let (p, s, _) = ex.predict(x);
                (p, s)
            })
            .collect();
        let names = model.feature_names.clone();
        let f = rlshap_fidelity::compare(&names, &exact, &got, 2).expect("cmp");
        println!(
            "{actor} {set}: {} states, {ms:.3} ms/state (exact {exact_ms:.2} ms), mean {:.4} max {:.4} top1 {:.1}% sign {:.1}% resid {:.1e}",
            f.n_states, f.mean_abs_diff, f.max_abs_diff, 100.0 * f.top1_agreement, 100.0 * f.sign_agreement, f.max_residual
        );
        for tau in [0.01, 0.02, 0.03, 0.05, 0.08, 0.12] {
            let (mut fb, mut sum, mut mx) = (0usize, 0.0, 0.0f64);
            for ((p, s), e) in preds.iter().zip(&exact) {
                if *s > tau {
                    fb += 1;
                    continue;
                }
                for (a, b) in p.iter().zip(&e.phi) {
                    let d = (a - b).abs();
                    sum += d;
                    mx = mx.max(d);
                }
            }
            let share = fb as f64 / preds.len() as f64;
            println!(
                "   disagreement > {tau}: fallback {:.2} %, mean {:.4} max {:.4}, est {:.3} ms/state",
                100.0 * share, sum / (preds.len() * m) as f64, mx, ms + share * exact_ms
            );
        }
        // Correlation: worst states' spread.
        for w in &f.worst {
            println!(
                "   worst state {} {:.3} {} spread {:.3}",
                w.index, w.max_abs_diff, w.feature, preds[w.index].1
            );
        }
    }
}

/// `measure ACTOR indicator AMORTIZED_FILE SETS`: hit rates of deep's gap estimated against the
/// amortized explainer (max_i |φ_deep − φ_amortized|) and of the cancelled mass.
fn indicator(actor: &str, file: &str, sets: &str) {
    use rlshap_fidelity::{AmortizedExplainer, AmortizedModel};
    let (model, bg) = setup(actor);
    let m = model.n_inputs();
    let am = AmortizedModel::load(Path::new(file)).expect("file");
    let amx = AmortizedExplainer::new(&model.actor, &model.model_id(), &bg, am, true).expect("am");
    let deepx = rlshap_shap::DeepExplainer::new(&model.actor, &bg).expect("deep");
    for set in sets.split(',') {
        let xs = states(actor, &model, set);
        let exact = exact_cached(actor, set, &model, &bg, &xs);
        let t = Instant::now();
        let deep = deepx.explain_many(&xs, false).expect("deep");
        let deep_ms = t.elapsed().as_secs_f64() * 1e3 / (xs.len() / m) as f64;
        let t = Instant::now();
        let am = amx.explain_many(&xs, false).expect("am");
        let am_ms = t.elapsed().as_secs_f64() * 1e3 / (xs.len() / m) as f64;
        let gap = |a: &Explanation, b: &Explanation| {
            a.phi
                .iter()
                .zip(&b.phi)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        let truth: Vec<f64> = deep.iter().zip(&exact).map(|(d, e)| gap(d, e)).collect();
        let est: Vec<f64> = deep.iter().zip(&am).map(|(d, a)| gap(d, a)).collect();
        let big = truth.iter().filter(|&&t| t > 0.5).count();
        let small = truth.iter().filter(|&&t| t < 0.05).count();
        println!("{actor} {set}: {} states, deep {deep_ms:.3} ms, amortized {am_ms:.3} ms; max|Δφ| > 0.5: {big}, < 0.05: {small}", truth.len());
        for thr in [0.1, 0.15, 0.2, 0.25, 0.3] {
            let hit = truth
                .iter()
                .zip(&est)
                .filter(|(t, c)| **t > 0.5 && **c > thr)
                .count();
            let fa = truth
                .iter()
                .zip(&est)
                .filter(|(t, c)| **t < 0.05 && **c > thr)
                .count();
            println!(
                "  est gap > {thr}: hits {hit}/{big} ({:.1} %), false {fa}/{small} ({:.1} %)",
                100.0 * hit as f64 / big.max(1) as f64,
                100.0 * fa as f64 / small.max(1) as f64
            );
        }
    }
}
