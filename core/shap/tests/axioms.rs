//! Shapley axioms (efficiency, symmetry, dummy, linearity) for every method, and the linear
//! model's closed form `φ_i = w_i (x_i − E[b_i])`.

#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;

use common::*;
use rlshap_nn::{Activation, Mlp};
use rlshap_shap::{
    build_explainer, BackgroundSet, DeepExplainer, ExactExplainer, Explainer, FnModel,
    KernelExplainer, Method, Options,
};

const M: usize = 7;

fn all_methods(net: &Mlp<f64>, bg: &BackgroundSet) -> Vec<(Method, Box<dyn Explainer + Send>)> {
    Method::ALL
        .into_iter()
        .map(|m| {
            let e = build_explainer(m, net, bg, &Options::default()).expect("explainer");
            (m, e)
        })
        .collect()
}

#[test]
fn efficiency_for_every_method_and_precision() {
    let net = random_mlp(1, &[M, 64, 64, 1], Activation::Tanh, 2.5);
    let bg = BackgroundSet::new(M, random_rows(2, 25, M), Some(random_weights(3, 25))).expect("bg");
    let xs = random_rows(4, 5, M);
    for (method, e) in all_methods(&net, &bg) {
        for x in xs.chunks(M) {
            let ex = e.explain(x).expect("explain");
            assert!(
                ex.residual().abs() <= 1e-10,
                "{method}: {:e}",
                ex.residual()
            );
        }
    }
    let net32 = net.cast::<f32>();
    for method in Method::ALL {
        let e = build_explainer(method, &net32, &bg, &Options::default()).expect("explainer");
        for x in xs.chunks(M) {
            let ex = e.explain(x).expect("explain");
            assert!(
                ex.residual().abs() <= 1e-6,
                "{method} f32: {:e}",
                ex.residual()
            );
        }
    }
}

#[test]
fn symmetric_features_get_equal_values() {
    // Inputs 1 and 4 have identical weight columns; the state and every background row have
    // equal values in them, so v(S ∪ {1}) = v(S ∪ {4}) for every S.
    let mut net = random_mlp(5, &[M, 48, 48, 1], Activation::Tanh, 2.5);
    let col: Vec<f64> = net.layers[0].weight.column(1).iter().copied().collect();
    for (r, v) in col.iter().enumerate() {
        net.layers[0].weight[(r, 4)] = *v;
    }
    let mut rows = random_rows(6, 20, M);
    for r in rows.chunks_mut(M) {
        r[4] = r[1];
    }
    let bg = BackgroundSet::new(M, rows, None).expect("bg");
    let mut x = random_rows(7, 1, M);
    x[4] = x[1];
    for (method, e) in all_methods(&net, &bg) {
        let ex = e.explain(&x).expect("explain");
        assert!(ex.phi[1].abs() > 1e-4, "{method}: trivial test");
        assert!(
            (ex.phi[1] - ex.phi[4]).abs() <= 1e-10,
            "{method}: {} vs {}",
            ex.phi[1],
            ex.phi[4]
        );
    }
}

#[test]
fn dummy_feature_gets_zero() {
    // Input 5 has zero weights into the first layer: f does not depend on it.
    let mut net = random_mlp(8, &[M, 48, 48, 1], Activation::Tanh, 2.5);
    for r in 0..net.layers[0].n_out() {
        net.layers[0].weight[(r, 5)] = 0.0;
    }
    let bg = background(9, 20, M);
    let x = random_rows(10, 1, M);
    for (method, e) in all_methods(&net, &bg) {
        let ex = e.explain(&x).expect("explain");
        assert!(ex.phi[5].abs() <= 1e-12, "{method}: {}", ex.phi[5]);
        assert!(ex.phi.iter().map(|p| p.abs()).sum::<f64>() > 1e-3);
    }
}

#[test]
fn linearity_of_exact_and_kernel() {
    // φ[2f + g] = 2 φ[f] + φ[g].
    let f = random_mlp(11, &[M, 32, 32, 1], Activation::Tanh, 2.5);
    let g = random_mlp(12, &[M, 32, 1], Activation::Relu, 2.5);
    let bg = background(13, 20, M);
    let x = random_rows(14, 1, M);
    let (f2, g2) = (f.clone(), g.clone());
    let h = FnModel::new(M, move |z: &[f64]| {
        2.0 * f2.forward(z)[0] + g2.forward(z)[0]
    });
    let eh = ExactExplainer::for_model(h, &bg)
        .expect("h")
        .explain(&x)
        .expect("h");
    let ef = ExactExplainer::new(&f, &bg)
        .expect("f")
        .explain(&x)
        .expect("f");
    let eg = ExactExplainer::new(&g, &bg)
        .expect("g")
        .explain(&x)
        .expect("g");
    for i in 0..M {
        assert!((eh.phi[i] - (2.0 * ef.phi[i] + eg.phi[i])).abs() <= 1e-12);
    }
    assert!((eh.base_value - (2.0 * ef.base_value + eg.base_value)).abs() <= 1e-12);
    // Kernel SHAP with sampling (M = 10, 300 of 1022 coalitions): the least-squares fit is
    // linear in the values, so linearity holds for the same sampled coalitions.
    let m = 10;
    let f = random_mlp(15, &[m, 32, 1], Activation::Tanh, 2.5);
    let g = random_mlp(16, &[m, 32, 1], Activation::Tanh, 2.5);
    let bg = background(17, 10, m);
    let x = random_rows(18, 1, m);
    let (f2, g2) = (f.clone(), g.clone());
    let h = FnModel::new(m, move |z: &[f64]| {
        2.0 * f2.forward(z)[0] + g2.forward(z)[0]
    });
    let kh = KernelExplainer::for_model(h, &bg, 300)
        .expect("h")
        .explain(&x)
        .expect("h");
    let kf = KernelExplainer::new(&f, &bg, 300)
        .expect("f")
        .explain(&x)
        .expect("f");
    let kg = KernelExplainer::new(&g, &bg, 300)
        .expect("g")
        .explain(&x)
        .expect("g");
    for i in 0..m {
        assert!((kh.phi[i] - (2.0 * kf.phi[i] + kg.phi[i])).abs() <= 1e-10);
    }
}

#[test]
fn linear_model_closed_form_for_every_method() {
    let w = [0.7, -1.3, 0.0, 2.1, -0.4, 0.9, 1.6];
    let net = linear(&w, 0.3);
    let bg =
        BackgroundSet::new(M, random_rows(20, 30, M), Some(random_weights(21, 30))).expect("bg");
    let mean = bg.mean();
    let x = random_rows(22, 1, M);
    let want: Vec<f64> = (0..M).map(|i| w[i] * (x[i] - mean[i])).collect();
    for (method, e) in all_methods(&net, &bg) {
        let ex = e.explain(&x).expect("explain");
        let gap = max_abs_diff(&ex.phi, &want);
        assert!(gap <= 1e-12, "{method}: {gap:e}");
    }
    // Sampled Kernel SHAP is exact for an additive model too (M = 12, 100 coalitions).
    let w12: Vec<f64> = (0..12).map(|i| (i as f64 * 0.7).sin()).collect();
    let net = linear(&w12, -0.2);
    let bg = background(23, 15, 12);
    let mean = bg.mean();
    let x = random_rows(24, 1, 12);
    let ex = KernelExplainer::new(&net, &bg, 100)
        .expect("kernel")
        .explain(&x)
        .expect("explain");
    for i in 0..12 {
        assert!((ex.phi[i] - w12[i] * (x[i] - mean[i])).abs() <= 1e-10);
    }
    // DeepSHAP on the same 12-input linear model.
    let deep = DeepExplainer::new(&net, &bg)
        .expect("deep")
        .explain(&x)
        .expect("deep");
    for i in 0..12 {
        assert!((deep.phi[i] - w12[i] * (x[i] - mean[i])).abs() <= 1e-12);
    }
}
