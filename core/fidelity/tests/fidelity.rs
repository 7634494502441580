//! The fidelity table on a hand-computed case, DeepSHAP's cancellation warning at the known
//! cancelling state, the amortized explainer's file, determinism and its bar on a reduced set
//! (every 10th paper-route state and every 10th step of two held-out tracks; the full bar is
//! `rlshap amortize`'s held-out check and `rlshap explain --compare exact`, README "Fidelity").

use rlshap_fidelity::build::{exact_values, normalize};
use rlshap_fidelity::cancel::{cancelled_mass, check, check_against, CANCELLATION_WARN};
use rlshap_fidelity::{
    collect, compare, AmortizedExplainer, AmortizedModel, TrainConfig, TrainingSet,
};
use rlshap_nn::ActorModel;
use rlshap_shap::{BackgroundSet, DeepExplainer, Explainer, Explanation};
use rlshap_sim::Track;
use std::path::{Path, PathBuf};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
}

fn shipped() -> (ActorModel, BackgroundSet) {
    let model = ActorModel::load(&repo("models/ddpg_longicontrol.safetensors")).expect("model");
    let b = model.background.clone().expect("stored background");
    let bg =
        BackgroundSet::new(model.n_inputs(), normalize(&model, &b.states), b.weights).expect("bg");
    (model, bg)
}

fn ex(phi: &[f64]) -> Explanation {
    Explanation {
        base_value: 0.1,
        fx: 0.1 + phi.iter().sum::<f64>(),
        phi: phi.to_vec(),
    }
}

#[test]
fn fidelity_table_of_a_small_case() {
    let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
    let reference = vec![ex(&[0.5, -0.2, 0.0]), ex(&[0.1, 0.3, -0.05])];
    let method = vec![ex(&[0.4, -0.2, 0.1]), ex(&[-0.1, 0.3, -0.05])];
    let f = compare(&names, &reference, &method, 1).expect("compare");
    assert_eq!(f.n_states, 2);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    // a: |Δ| = 0.1, 0.2; b: 0, 0; c: 0.1, 0.
    assert!(close(f.features[0].mean_abs_diff, 0.15) && close(f.features[0].max_abs_diff, 0.2));
    assert_eq!(f.features[0].max_state, 1);
    assert!(close(f.features[1].mean_abs_diff, 0.0));
    assert!(close(f.features[2].max_abs_diff, 0.1) && f.features[2].max_state == 0);
    assert!(close(f.mean_abs_diff, 0.4 / 6.0) && close(f.max_abs_diff, 0.2));
    assert!(close(f.mean_abs_ref, 1.15 / 6.0));
    // Signs: significant reference values are a(0.5, 0.1), b(−0.2, 0.3), c(−0.05); state 1's a
    // flips: 4 of 5 agree. c's 0.0 at state 0 is not significant.
    assert_eq!(f.features[0].significant, 2);
    assert!(close(f.features[0].sign_agreement, 0.5));
    assert!(close(f.sign_agreement, 0.8));
    // Top feature: state 0 a/a, state 1 b/b (|−0.1| < 0.3).
    assert!(close(f.top1_agreement, 1.0));
    assert_eq!(f.worst.len(), 1);
    assert_eq!(f.worst[0].index, 1);
    assert_eq!(f.worst[0].feature, "a");
    assert!(f.max_residual < 1e-15);
    let text = f.to_text("m", "exact");
    assert!(text.contains("m against exact, 2 states"), "{text}");
}

/// The shipped actor's state 342 of the paper route (v = 11.56 m/s, limit 11.11 m/s,
/// prev_acceleration −3.0).
fn state_342(model: &ActorModel) -> Vec<f64> {
    let raw = collect::fixed_track(model, Track::preset("paper").expect("paper"), 1).expect("s");
    let m = model.n_inputs();
    let s = raw[342 * m..343 * m].to_vec();
    assert!(
        (s[0] - 11.56).abs() < 0.01 && (s[1] + 3.0).abs() < 0.01,
        "{s:?}"
    );
    assert!((s[2] - 40.0 / 3.6).abs() < 1e-3, "{s:?}");
    normalize(model, &s)
}

#[test]
fn cancellation_warning_at_the_known_cancelling_state() {
    let (model, bg) = shipped();
    let net = model.actor.cast::<f64>();
    let x = state_342(&model);
    let deep = DeepExplainer::new(&net, &bg)
        .expect("deep")
        .explain(&x)
        .expect("deep");
    // DeepSHAP itself: velocity ≈ +9.25, current limit ≈ −10.08, additive.
    assert!((deep.phi[0] - 9.25).abs() < 0.01 && (deep.phi[2] + 10.08).abs() < 0.01);
    assert!(deep.residual().abs() < 1e-9);
    assert!(cancelled_mass(&deep.phi) > 18.0);
    let w = check(&deep, &model.feature_names).expect("flagged");
    assert!(
        w.contains("velocity +9.2") && w.contains("current_speed_limit -10.0"),
        "{w}"
    );
    // Exact values at the same state cancel little and are not flagged.
    let exact = rlshap_shap::ExactExplainer::new(&net, &bg)
        .expect("e")
        .explain(&x)
        .expect("e");
    assert!(
        cancelled_mass(&exact.phi) < CANCELLATION_WARN,
        "{:?}",
        exact.phi
    );
    assert!(check(&exact, &model.feature_names).is_none());
    // Against the committed amortized explainer (an estimate of exact values): flagged, and
    // the exact values themselves are not.
    let am = AmortizedModel::load(&repo("models/ddpg_longicontrol.amortized.safetensors"))
        .expect("committed file");
    let est = AmortizedExplainer::new(&model.actor, &model.model_id(), &bg, am, false)
        .expect("ex")
        .explain(&x)
        .expect("estimate");
    let w = check_against(&deep, &est, &model.feature_names).expect("flagged");
    assert!(w.contains("from the amortized estimate"), "{w}");
    assert!(check_against(&exact, &est, &model.feature_names).is_none());
}

#[test]
fn training_is_deterministic_and_the_file_round_trips() {
    let (model, bg) = shipped();
    let raw = collect::random_tracks(&model, 123, 1, 20).expect("states");
    let states = normalize(&model, &raw);
    let exact = exact_values(&model, &bg, &states).expect("exact");
    let data = TrainingSet {
        states: states.clone(),
        exact,
    };
    let cfg = TrainConfig {
        hidden: vec![16, 16],
        epochs: 3,
        seed: 9,
        ..TrainConfig::default()
    };
    let id = model.model_id();
    let train = || {
        AmortizedModel::train(&model, &bg, &data, &cfg, 2, &mut |_, _, _| {})
            .expect("train")
            .0
    };
    let (a, b) = (train(), train());
    assert_eq!(a, b, "same data and seed, same model");
    let bytes = a.to_bytes().expect("bytes");
    let back = AmortizedModel::from_bytes(&bytes).expect("parse");
    assert_eq!(back, a);
    // For another background or actor it refuses to explain.
    let other = bg.kmeans(5, true, 0).expect("km");
    let e = AmortizedExplainer::new(&model.actor, &id, &other, a.clone(), true)
        .err()
        .expect("bg");
    assert!(e.contains("background"), "{e}");
    let e = AmortizedExplainer::new(&model.actor, "other-1234", &bg, a.clone(), true)
        .err()
        .expect("actor");
    assert!(e.contains("trained for actor"), "{e}");
    // Damaged files are errors, not panics.
    for cut in [0, 8, bytes.len() / 2, bytes.len() - 1] {
        assert!(AmortizedModel::from_bytes(&bytes[..cut]).is_err());
    }
}

/// The committed amortized explainer of the shipped actor on a reduced set.
#[test]
fn shipped_amortized_explainer_on_a_reduced_set() {
    let (model, bg) = shipped();
    let am = AmortizedModel::load(&repo("models/ddpg_longicontrol.amortized.safetensors"))
        .expect("committed file");
    let ex = AmortizedExplainer::new(&model.actor, &model.model_id(), &bg, am, true).expect("ex");
    let mut raw = collect::fixed_track(&model, Track::preset("paper").expect("p"), 10).expect("s");
    raw.extend(collect::random_tracks(&model, 7, 2, 10).expect("tracks"));
    let xs = normalize(&model, &raw);
    let exact = exact_values(&model, &bg, &xs).expect("exact");
    let got = ex.explain_many(&xs, false).expect("amortized");
    let f = compare(&model.feature_names, &exact, &got, 3).expect("compare");
    eprint!("{}", f.to_text("amortized", "exact"));
    assert!(f.n_states > 200, "{}", f.n_states);
    assert!(f.mean_abs_diff <= 0.02, "mean |Δφ| {}", f.mean_abs_diff);
    assert!(f.max_residual <= 1e-6, "residual {}", f.max_residual);
    assert!(
        f.max_abs_diff <= MAX_GAP_REDUCED,
        "max |Δφ| {}",
        f.max_abs_diff
    );
}

/// The max |Δφ| the reduced set must stay within (see the README's fidelity table for the
/// full-set figures).
const MAX_GAP_REDUCED: f64 = 0.15;
