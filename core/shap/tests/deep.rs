//! DeepSHAP: the rescale rule by hand, its gradient fallback, the background average, equality
//! with exact Shapley values where DeepLIFT is exact, and its gap from exact on an actor.

#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;

use common::*;
use nalgebra::{DMatrix, DVector};
use rlshap_nn::{Activation, Layer, Mlp};
use rlshap_shap::{BackgroundSet, DeepExplainer, ExactExplainer, Explainer};

/// 2 → 2 (ReLU) → 1 (tanh) with hand-picked weights.
fn tiny(b1: [f64; 2]) -> Mlp<f64> {
    Mlp {
        layers: vec![
            Layer {
                weight: DMatrix::from_row_slice(2, 2, &[1.0, -1.0, 0.5, 2.0]),
                bias: DVector::from_vec(b1.to_vec()),
                activation: Activation::Relu,
            },
            Layer {
                weight: DMatrix::from_row_slice(1, 2, &[1.5, -0.75]),
                bias: DVector::from_vec(vec![0.2]),
                activation: Activation::Tanh,
            },
        ],
    }
}

fn relu(z: f64) -> f64 {
    z.max(0.0)
}

#[test]
fn rescale_rule_by_hand() {
    let net = tiny([0.1, -0.3]);
    let x = [0.9, 0.2];
    let b = [0.1, 0.6];
    // Hidden pre-activations.
    let zx = [x[0] - x[1] + 0.1, 0.5 * x[0] + 2.0 * x[1] - 0.3];
    let zb = [b[0] - b[1] + 0.1, 0.5 * b[0] + 2.0 * b[1] - 0.3];
    let m1: Vec<f64> = (0..2)
        .map(|j| (relu(zx[j]) - relu(zb[j])) / (zx[j] - zb[j]))
        .collect();
    let ox = 1.5 * relu(zx[0]) - 0.75 * relu(zx[1]) + 0.2;
    let ob = 1.5 * relu(zb[0]) - 0.75 * relu(zb[1]) + 0.2;
    let mo = (ox.tanh() - ob.tanh()) / (ox - ob);
    let w1 = [[1.0, -1.0], [0.5, 2.0]];
    let w2 = [1.5, -0.75];
    let want: Vec<f64> = (0..2)
        .map(|i| (x[i] - b[i]) * mo * (0..2).map(|j| w2[j] * m1[j] * w1[j][i]).sum::<f64>())
        .collect();
    let bg = BackgroundSet::single(&b).expect("bg");
    let e = DeepExplainer::new(&net, &bg)
        .expect("deep")
        .explain(&x)
        .expect("deep");
    assert!(
        max_abs_diff(&e.phi, &want) <= 1e-14,
        "{:?} vs {want:?}",
        e.phi
    );
    assert!((e.fx - ox.tanh()).abs() <= 1e-15);
    assert!((e.base_value - ob.tanh()).abs() <= 1e-15);
    // Per background row the attributions sum to tanh(z_x) − tanh(z_b).
    assert!(e.residual().abs() <= 1e-15);
}

#[test]
fn gradient_replaces_the_ratio_where_the_input_difference_vanishes() {
    // x and b differ, but hidden unit 0 (weights +1, −1) sees the same input in both: Δz = 0.
    // Its multiplier is then the ReLU gradient at the background row: 1 if z_b > 0, else 0.
    let x = [0.3, 0.3];
    let b = [0.7, 0.7];
    let bg = BackgroundSet::single(&b).expect("bg");
    for (bias0, grad0) in [(0.1, 1.0), (-0.1, 0.0)] {
        let net = tiny([bias0, -0.3]);
        let zx1 = 0.5 * x[0] + 2.0 * x[1] - 0.3;
        let zb1 = 0.5 * b[0] + 2.0 * b[1] - 0.3;
        let m1 = [grad0, (relu(zx1) - relu(zb1)) / (zx1 - zb1)];
        let h0 = relu(bias0); // unit 0's activation, the same for x and b
        let ox = 1.5 * h0 - 0.75 * relu(zx1) + 0.2;
        let ob = 1.5 * h0 - 0.75 * relu(zb1) + 0.2;
        let mo = (ox.tanh() - ob.tanh()) / (ox - ob);
        let w1 = [[1.0, -1.0], [0.5, 2.0]];
        let w2 = [1.5, -0.75];
        let want: Vec<f64> = (0..2)
            .map(|i| (x[i] - b[i]) * mo * (0..2).map(|j| w2[j] * m1[j] * w1[j][i]).sum::<f64>())
            .collect();
        let e = DeepExplainer::new(&net, &bg)
            .expect("deep")
            .explain(&x)
            .expect("deep");
        assert!(
            max_abs_diff(&e.phi, &want) <= 1e-14,
            "bias {bias0}: {:?} vs {want:?}",
            e.phi
        );
        assert!(e.residual().abs() <= 1e-14);
    }
}

#[test]
fn background_average_is_the_weighted_mean_of_single_row_explanations() {
    let m = 7;
    let net = random_mlp(1, &[m, 40, 40, 1], Activation::Tanh, 2.5);
    let rows = random_rows(2, 9, m);
    let w = random_weights(3, 9);
    let bg = BackgroundSet::new(m, rows.clone(), Some(w.clone())).expect("bg");
    let x = random_rows(4, 1, m);
    let all = DeepExplainer::new(&net, &bg)
        .expect("deep")
        .explain(&x)
        .expect("deep");
    let total: f64 = w.iter().sum();
    let mut phi = vec![0.0; m];
    let mut base = 0.0;
    for (r, wk) in rows.chunks(m).zip(&w) {
        let one = BackgroundSet::single(r).expect("bg");
        let e = DeepExplainer::new(&net, &one)
            .expect("deep")
            .explain(&x)
            .expect("deep");
        for i in 0..m {
            phi[i] += wk / total * e.phi[i];
        }
        base += wk / total * e.base_value;
    }
    assert!(max_abs_diff(&all.phi, &phi) <= 1e-13);
    assert!((all.base_value - base).abs() <= 1e-14);
}

#[test]
fn deep_equals_exact_for_an_additive_network() {
    // Every hidden unit reads one input and the output is linear: f(x) = Σ_i g_i(x_i), for
    // which the rescale rule gives g_i(x_i) − g_i(b_i) per row, the exact Shapley value.
    let m = 7;
    let mut net = random_mlp(5, &[m, 21, 1], Activation::Identity, 3.0);
    for r in 0..21 {
        for c in 0..m {
            if r % m != c {
                net.layers[0].weight[(r, c)] = 0.0;
            }
        }
    }
    let bg = BackgroundSet::new(m, random_rows(6, 25, m), Some(random_weights(7, 25))).expect("bg");
    let deep = DeepExplainer::new(&net, &bg).expect("deep");
    let exact = ExactExplainer::new(&net, &bg).expect("exact");
    for x in random_rows(8, 4, m).chunks(m) {
        let d = deep.explain(x).expect("deep");
        let e = exact.explain(x).expect("exact");
        assert!(max_abs_diff(&d.phi, &e.phi) <= 1e-12);
        assert!(d.phi.iter().any(|p| p.abs() > 1e-3));
    }
}

#[test]
fn deep_vs_exact_on_a_random_actor() {
    // The shipped architecture 7-256-256-1 (ReLU, ReLU, tanh) in f32, background K = 100.
    let m = 7;
    let net = random_mlp(11, &[m, 256, 256, 1], Activation::Tanh, 2.0).cast::<f32>();
    let bg = background(12, 100, m);
    let deep = DeepExplainer::new(&net, &bg).expect("deep");
    let exact = ExactExplainer::new(&net, &bg).expect("exact");
    let xs = random_rows(13, 20, m);
    // Many states with per-worker buffers give the single-state results.
    let many = deep.explain_many(&xs, true).expect("many");
    assert_eq!(many, deep.explain_many(&xs, false).expect("many"));
    assert_eq!(many[3], deep.explain(&xs[3 * m..4 * m]).expect("one"));
    assert!(deep.explain_many(&xs[..10], false).is_err());
    let (mut max_gap, mut sum_gap, mut sum_abs, mut n) = (0.0f64, 0.0, 0.0, 0);
    let mut top_agree = 0;
    for x in xs.chunks(m) {
        let d = deep.explain(x).expect("deep");
        let e = exact.explain(x).expect("exact");
        assert!(
            d.residual().abs() <= 1e-5,
            "deep residual {:e}",
            d.residual()
        );
        assert!((d.base_value - e.base_value).abs() <= 1e-6);
        assert!((d.fx - e.fx).abs() <= 1e-6);
        for i in 0..m {
            let gap = (d.phi[i] - e.phi[i]).abs();
            max_gap = max_gap.max(gap);
            sum_gap += gap;
            sum_abs += e.phi[i].abs();
            n += 1;
        }
        let arg = |v: &[f64]| {
            (0..m)
                .max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()))
                .unwrap_or(0)
        };
        top_agree += usize::from(arg(&d.phi) == arg(&e.phi));
    }
    eprintln!(
        "deep vs exact, random 7-256-256-1 actor, K=100, 20 states: max |Δφ| = {max_gap:.4}, \
         mean |Δφ| = {:.4}, mean |φ_exact| = {:.4}, top feature agrees in {top_agree}/20",
        sum_gap / n as f64,
        sum_abs / n as f64
    );
    // DeepSHAP is an approximation, but a close one on this kind of network.
    assert!(
        sum_gap < 0.25 * sum_abs,
        "mean gap {} vs mean |φ| {}",
        sum_gap / n as f64,
        sum_abs / n as f64
    );
    assert!(top_agree >= 15);
}
