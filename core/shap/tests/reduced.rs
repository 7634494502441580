//! The reduced exact enumeration (per-row null players, each distinct hybrid row once) against
//! the plain one over all `2^m − 2` coalitions × K rows: equal to 1e-12 in f64 on random data
//! with repeated values and on driving data (the shipped actor, its stored background and the
//! states of the committed `bags/paper_route` run).

mod common;

use common::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_msgs::{Explanation as ExplanationMsg, RosMsg};
use rlshap_nn::model::ActorModel;
use rlshap_nn::{Activation, Mlp};
use rlshap_shap::{BackgroundSet, ExactExplainer, Explainer, FnModel};
use std::path::Path;

/// `k` rows whose features take few distinct values (like speed limits), some continuous.
fn discrete_rows(seed: u64, k: usize, m: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..k * m)
        .map(|i| match i % m % 3 {
            0 => rng.random::<f64>(),
            1 => [0.1, 0.5, 0.9][rng.random_range(0..3)],
            _ => [0.0, -0.0, 0.25, 0.75][rng.random_range(0..4)],
        })
        .collect()
}

fn assert_same(
    what: &str,
    reduced: &dyn Explainer,
    plain: &dyn Explainer,
    states: &[f64],
    tol: f64,
) {
    let m = reduced.n_features();
    for (s, x) in states.chunks_exact(m).enumerate() {
        let a = reduced.explain(x).expect("reduced");
        let b = plain.explain(x).expect("plain");
        let gap = max_abs_diff(&a.phi, &b.phi);
        assert!(gap <= tol, "{what}, state {s}: max |φ − plain| = {gap:e}");
        assert_eq!(a.base_value, b.base_value, "{what}");
        assert_eq!(a.fx, b.fx, "{what}");
        assert!(
            a.residual().abs() <= 1e-12,
            "{what}: residual {:e}",
            a.residual()
        );
    }
}

#[test]
fn reduced_equals_plain_on_random_data_with_repeats() {
    let m = 7;
    for seed in 0..3u64 {
        let net: Mlp<f64> = random_mlp(seed, &[m, 48, 48, 1], Activation::Tanh, 2.0);
        let k = 40;
        let rows = discrete_rows(10 + seed, k, m);
        let bg =
            BackgroundSet::new(m, rows.clone(), Some(random_weights(20 + seed, k))).expect("bg");
        // States: fresh draws from the same value sets, some background rows themselves, and
        // uniform ones (every feature differs from every row).
        let mut states = discrete_rows(30 + seed, 6, m);
        states.extend_from_slice(&rows[..2 * m]);
        states.extend(random_rows(40 + seed, 2, m));
        let plain = ExactExplainer::new(&net, &bg)
            .expect("e")
            .with_reduction(false);
        for (block, parallel) in [(256, false), (7, true), (1, false)] {
            let reduced = ExactExplainer::new(&net, &bg)
                .expect("e")
                .with_block_rows(block)
                .with_parallel(parallel);
            assert_same(
                &format!("seed {seed} block {block}"),
                &reduced,
                &plain,
                &states,
                1e-12,
            );
        }
        // The textbook enumeration agrees too (both weights and duplicates).
        let f = |z: &[f64]| net.forward(z)[0];
        let x = &states[..m];
        let (_, phi) = textbook_shapley(&f, x, &rows, bg.weights());
        let e = ExactExplainer::new(&net, &bg)
            .expect("e")
            .explain(x)
            .expect("x");
        assert!(max_abs_diff(&e.phi, &phi) <= 1e-12);
    }
}

#[test]
fn reduced_equals_plain_for_a_generic_model() {
    let m = 6;
    let f = |z: &[f64]| (z[0] * z[1] - z[2]).sin() + z[3] * z[4] * z[5] + z[0].exp();
    let bg = BackgroundSet::new(m, discrete_rows(5, 30, m), None).expect("bg");
    let reduced = ExactExplainer::for_model(FnModel::new(m, f), &bg).expect("e");
    let plain = ExactExplainer::for_model(FnModel::new(m, f), &bg)
        .expect("e")
        .with_reduction(false);
    assert_same("FnModel", &reduced, &plain, &discrete_rows(6, 8, m), 1e-12);
}

fn repo(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
}

/// The normalized states of the explanations recorded in `bags/paper_route` (the shipped
/// actor on the paper route), in step order.
pub fn paper_route_states() -> Vec<f64> {
    let bag = rlshap_bag::Bag::open(&repo("bags/paper_route")).expect("bags/paper_route");
    let mut rows: Vec<(u32, Vec<f64>)> = bag
        .messages()
        .expect("messages")
        .iter()
        .filter(|m| m.type_name == ExplanationMsg::TYPE_NAME)
        .map(|m| {
            let e = ExplanationMsg::decode_cdr(&m.data).expect("explanation");
            (e.step, e.feature_values_normalized)
        })
        .collect();
    rows.sort_by_key(|r| r.0);
    rows.into_iter().flat_map(|r| r.1).collect()
}

#[test]
fn reduced_equals_plain_on_driving_data() {
    let model = ActorModel::load(&repo("models/ddpg_longicontrol.safetensors")).expect("model");
    let m = model.n_inputs();
    let stored = model.background.as_ref().expect("stored background");
    let mut rows = vec![0.0; stored.states.len()];
    for (r, o) in stored.states.chunks_exact(m).zip(rows.chunks_exact_mut(m)) {
        model.normalize(r, o);
    }
    let bg = BackgroundSet::new(m, rows, stored.weights.clone()).expect("bg");
    let states = paper_route_states();
    assert!(states.len() / m >= 700, "{} states", states.len() / m);
    // Every 25th state (30 states) and the first background rows.
    let mut some: Vec<f64> = states
        .chunks_exact(m)
        .step_by(25)
        .flatten()
        .copied()
        .collect();
    some.extend_from_slice(&bg.rows()[..5 * m]);
    let net = model.actor.cast::<f64>();
    let reduced = ExactExplainer::new(&net, &bg).expect("e");
    let plain = ExactExplainer::new(&net, &bg)
        .expect("e")
        .with_reduction(false);
    assert_same("driving f64", &reduced, &plain, &some, 1e-12);
    // In f32 the two round differently; they agree to f32 precision.
    let r32 = ExactExplainer::new(&model.actor, &bg).expect("e");
    let p32 = ExactExplainer::new(&model.actor, &bg)
        .expect("e")
        .with_reduction(false);
    for x in some.chunks_exact(m).take(10) {
        let (a, b) = (r32.explain(x).expect("x"), p32.explain(x).expect("x"));
        assert!(max_abs_diff(&a.phi, &b.phi) <= 1e-5);
    }
}
