//! The exact explainer against a textbook subset enumeration, its feature reduction, precision,
//! blocking and parallel paths.

#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;

use common::*;
use rlshap_nn::{Activation, Mlp};
use rlshap_shap::{BackgroundSet, ExactExplainer, Explainer, FnModel, MlpGame};

fn actor_like(seed: u64, m: usize) -> Mlp<f64> {
    random_mlp(seed, &[m, 32, 32, 1], Activation::Tanh, 2.0)
}

#[test]
fn exact_equals_textbook_shapley_to_1e_10() {
    for seed in 0..3u64 {
        let m = 7;
        let net = actor_like(seed, m);
        let rows = random_rows(100 + seed, 20, m);
        let w = random_weights(200 + seed, 20);
        let bg = BackgroundSet::new(m, rows.clone(), Some(w.clone())).expect("bg");
        let ex = ExactExplainer::new(&net, &bg).expect("explainer");
        let f = |z: &[f64]| net.forward(z)[0];
        for xs in 0..3u64 {
            let x = random_rows(300 + 10 * seed + xs, 1, m);
            let e = ex.explain(&x).expect("explain");
            let (base, phi) = textbook_shapley(&f, &x, &rows, &w);
            assert!(
                (e.base_value - base).abs() <= 1e-10,
                "{} {base}",
                e.base_value
            );
            let gap = max_abs_diff(&e.phi, &phi);
            assert!(gap <= 1e-10, "seed {seed}: max |φ − textbook| = {gap:e}");
            assert!((e.fx - f(&x)).abs() <= 1e-12);
            assert!(e.residual().abs() <= 1e-10, "residual {:e}", e.residual());
        }
    }
}

#[test]
fn constant_features_are_left_out_and_get_zero() {
    // 8 inputs; feature 7 is the same (0.2) in the state and in every background row, feature 3
    // varies only in the state — only feature 7 is a null player.
    let m = 8;
    let net = actor_like(9, m);
    let mut rows = random_rows(10, 15, m);
    for r in rows.chunks_mut(m) {
        r[7] = 0.2;
    }
    let bg = BackgroundSet::new(m, rows.clone(), None).expect("bg");
    let mut x = random_rows(11, 1, m);
    x[7] = 0.2;
    assert_eq!(
        rlshap_shap::varying_features(&x, &bg),
        vec![0, 1, 2, 3, 4, 5, 6]
    );
    let e = ExactExplainer::new(&net, &bg)
        .expect("explainer")
        .explain(&x)
        .expect("explain");
    assert_eq!(e.phi[7], 0.0);
    let f = |z: &[f64]| net.forward(z)[0];
    let (_, phi) = textbook_shapley(&f, &x, &rows, &[1.0; 15]);
    assert!(phi[7].abs() < 1e-15);
    assert!(max_abs_diff(&e.phi, &phi) <= 1e-10);
    // A state equal to the only background row: every feature is null, φ = 0, f(x) = φ0.
    let one = BackgroundSet::single(&x).expect("bg");
    let e = ExactExplainer::new(&net, &one)
        .expect("explainer")
        .explain(&x)
        .expect("explain");
    assert!(e.phi.iter().all(|&p| p == 0.0));
    assert_eq!(e.fx, e.base_value);
}

#[test]
fn network_fast_path_equals_generic_model_path_blocking_and_parallel() {
    let m = 7;
    let net = actor_like(3, m);
    let bg = background(4, 37, m);
    let x = random_rows(5, 1, m);
    let fast = ExactExplainer::new(&net, &bg).expect("explainer");
    let e = fast.explain(&x).expect("explain");
    let net2 = net.clone();
    let generic = ExactExplainer::for_model(FnModel::new(m, move |z| net2.forward(z)[0]), &bg)
        .expect("explainer");
    let g = generic.explain(&x).expect("explain");
    assert!(max_abs_diff(&e.phi, &g.phi) <= 1e-12);
    for block in [1, 7, 64, 100, 4096] {
        let b = fast
            .clone()
            .with_block_rows(block)
            .explain(&x)
            .expect("explain");
        assert!(max_abs_diff(&e.phi, &b.phi) <= 1e-12, "block {block}");
    }
    // The general block path (used for sampled coalition lists) gives the same values as the
    // subset-table path of complete lists.
    let general = ExactExplainer::from_game(
        MlpGame::new(&net, &bg)
            .expect("game")
            .with_subset_table(false),
    );
    for block in [1, 50, 256] {
        let gb = ExactExplainer::from_game(
            MlpGame::new(&net, &bg)
                .expect("game")
                .with_subset_table(false)
                .with_block_rows(block),
        )
        .explain(&x)
        .expect("explain");
        assert!(
            max_abs_diff(&e.phi, &gb.phi) <= 1e-12,
            "general block {block}"
        );
    }
    assert_eq!(
        general
            .clone()
            .with_parallel(true)
            .explain(&x)
            .expect("explain"),
        general.explain(&x).expect("explain")
    );
    // Parallel coalition blocks add their partial sums in block order: bit-identical.
    let p = fast
        .clone()
        .with_parallel(true)
        .explain(&x)
        .expect("explain");
    assert_eq!(p, e);
    // Many states, serial and parallel over states.
    let xs = random_rows(6, 9, m);
    let serial = fast.explain_many(&xs, false).expect("many");
    let par = fast.explain_many(&xs, true).expect("many");
    assert_eq!(serial, par);
    assert_eq!(serial[0], fast.explain(&xs[..m]).expect("explain"));
}

#[test]
fn f32_and_f64_agree_and_both_are_additive() {
    let m = 7;
    let net = random_mlp(12, &[m, 256, 256, 1], Activation::Tanh, 2.0);
    let bg = background(13, 30, m);
    let x = random_rows(14, 1, m);
    let e64 = ExactExplainer::new(&net, &bg)
        .expect("f64")
        .explain(&x)
        .expect("explain");
    let e32 = ExactExplainer::new(&net.cast::<f32>(), &bg)
        .expect("f32")
        .explain(&x)
        .expect("explain");
    assert!(
        e64.residual().abs() <= 1e-10,
        "f64 residual {:e}",
        e64.residual()
    );
    assert!(
        e32.residual().abs() <= 1e-6,
        "f32 residual {:e}",
        e32.residual()
    );
    assert!(max_abs_diff(&e64.phi, &e32.phi) < 1e-4);
    assert!((e64.fx - e32.fx).abs() < 1e-5);
}

#[test]
fn bad_inputs_are_errors() {
    let m = 7;
    let net = actor_like(1, m);
    let bg = background(2, 5, m);
    let ex = ExactExplainer::new(&net, &bg).expect("explainer");
    assert!(ex.explain(&[0.0; 6]).is_err());
    let mut x = vec![0.5; m];
    x[2] = f64::NAN;
    assert!(ex.explain(&x).is_err());
    x[2] = f64::INFINITY;
    assert!(ex.explain(&x).is_err());
    assert!(ex.explain_many(&[0.0; 10], false).is_err());
    // Background with another feature count than the network's inputs.
    assert!(ExactExplainer::new(&net, &background(2, 5, 8)).is_err());
    // Networks that are not scalar or do not chain.
    let two_out = random_mlp(1, &[m, 4, 2], Activation::Tanh, 1.0);
    assert!(ExactExplainer::new(&two_out, &bg).is_err());
    let mut broken = actor_like(1, m);
    broken.layers.swap(0, 1);
    assert!(ExactExplainer::new(&broken, &bg).is_err());
    let mut nan = actor_like(1, m);
    nan.layers[1].bias[0] = f64::NAN;
    assert!(ExactExplainer::new(&nan, &bg).is_err());
    let empty: Mlp<f64> = Mlp { layers: vec![] };
    assert!(ExactExplainer::new(&empty, &bg).is_err());
}
