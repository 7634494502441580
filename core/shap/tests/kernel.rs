//! Kernel SHAP: exact with every coalition, close to exact when sampled, deterministic per seed.

#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;

use common::*;
use rlshap_nn::Activation;
use rlshap_shap::{default_samples, ExactExplainer, Explainer, KernelExplainer};

#[test]
fn full_enumeration_equals_exact() {
    let m = 7;
    let net = random_mlp(1, &[m, 64, 64, 1], Activation::Tanh, 2.5);
    let bg = background(2, 20, m);
    let exact = ExactExplainer::new(&net, &bg).expect("exact");
    // The default budget (2M + 2048) covers all 126 coalitions, and so does exactly 126.
    for samples in [default_samples(m), 126] {
        let kernel = KernelExplainer::new(&net, &bg, samples).expect("kernel");
        for x in random_rows(3, 4, m).chunks(m) {
            let e = exact.explain(x).expect("exact");
            let k = kernel.explain(x).expect("kernel");
            let gap = max_abs_diff(&e.phi, &k.phi);
            assert!(gap <= 1e-10, "samples {samples}: {gap:e}");
            assert_eq!(e.base_value, k.base_value);
        }
    }
}

#[test]
fn sampled_kernel_shap_approximates_exact_and_is_seeded() {
    // M = 11: 2046 coalitions; sample 600 of them.
    let m = 11;
    let net = random_mlp(4, &[m, 64, 64, 1], Activation::Tanh, 2.0);
    let bg = background(5, 12, m);
    let x = random_rows(6, 1, m);
    let e = ExactExplainer::new(&net, &bg)
        .expect("exact")
        .explain(&x)
        .expect("exact");
    let kernel = KernelExplainer::new(&net, &bg, 600)
        .expect("kernel")
        .with_seed(7);
    let k = kernel.explain(&x).expect("kernel");
    assert!(k.residual().abs() <= 1e-10);
    let scale = e.phi.iter().map(|p| p.abs()).fold(0.0, f64::max);
    let gap = max_abs_diff(&e.phi, &k.phi);
    assert!(gap <= 0.05 * scale, "gap {gap} vs scale {scale}");
    // Same seed → same values, serial or parallel; another seed → (slightly) different ones.
    assert_eq!(kernel.explain(&x).expect("again"), k);
    assert_eq!(
        kernel.clone().with_parallel(true).explain(&x).expect("par"),
        k
    );
    let other = kernel.clone().with_seed(8).explain(&x).expect("other");
    assert_ne!(other.phi, k.phi);
    // More samples → closer.
    let k2 = KernelExplainer::new(&net, &bg, 1800)
        .expect("kernel")
        .with_seed(7)
        .explain(&x)
        .expect("kernel");
    assert!(max_abs_diff(&e.phi, &k2.phi) < gap);
}

#[test]
fn zero_samples_is_an_error() {
    let net = random_mlp(1, &[3, 4, 1], Activation::Tanh, 1.0);
    assert!(KernelExplainer::new(&net, &background(1, 3, 3), 0).is_err());
}
