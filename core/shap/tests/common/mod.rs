//! Shared helpers of the integration tests: seeded random networks and backgrounds, and a
//! textbook Shapley computation written independently of the library.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_nn::{Activation, Layer, Mlp};
use rlshap_shap::BackgroundSet;

/// A dense network with the given widths; hidden layers ReLU, output `out_act`. Weights are
/// uniform in ±gain/√fan_in, biases in ±0.1.
pub fn random_mlp(seed: u64, widths: &[usize], out_act: Activation, gain: f64) -> Mlp<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = widths.len() - 1;
    let layers = (0..n)
        .map(|l| {
            let (i, o) = (widths[l], widths[l + 1]);
            let s = gain / (i as f64).sqrt();
            Layer {
                weight: DMatrix::from_fn(o, i, |_, _| rng.random_range(-s..s)),
                bias: DVector::from_fn(o, |_, _| rng.random_range(-0.1..0.1)),
                activation: if l + 1 == n {
                    out_act
                } else {
                    Activation::Relu
                },
            }
        })
        .collect();
    Mlp { layers }
}

/// A linear model `f(x) = w·x + c` as a one-layer network.
pub fn linear(w: &[f64], c: f64) -> Mlp<f64> {
    Mlp {
        layers: vec![Layer {
            weight: DMatrix::from_row_slice(1, w.len(), w),
            bias: DVector::from_vec(vec![c]),
            activation: Activation::Identity,
        }],
    }
}

/// `k` rows of `m` features uniform in [0, 1).
pub fn random_rows(seed: u64, k: usize, m: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..k * m).map(|_| rng.random::<f64>()).collect()
}

pub fn random_weights(seed: u64, k: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..k).map(|_| rng.random_range(0.1..2.0)).collect()
}

pub fn background(seed: u64, k: usize, m: usize) -> BackgroundSet {
    BackgroundSet::new(m, random_rows(seed, k, m), None).expect("valid background")
}

pub fn factorial(n: usize) -> f64 {
    (1..=n).map(|i| i as f64).product()
}

/// Textbook interventional Shapley values: for every feature i and every subset S of the other
/// features (as a list), `|S|!(M−|S|−1)!/M! · (v(S∪{i}) − v(S))` with
/// `v(S) = Σ_k w_k f(x_S, b_k)`. Returns `(v(∅), φ)`.
pub fn textbook_shapley(
    f: &dyn Fn(&[f64]) -> f64,
    x: &[f64],
    rows: &[f64],
    weights: &[f64],
) -> (f64, Vec<f64>) {
    let m = x.len();
    let total: f64 = weights.iter().sum();
    let value = |subset: &[usize]| -> f64 {
        let mut acc = 0.0;
        for (b, w) in rows.chunks(m).zip(weights) {
            let z: Vec<f64> = (0..m)
                .map(|j| if subset.contains(&j) { x[j] } else { b[j] })
                .collect();
            acc += w * f(&z);
        }
        acc / total
    };
    let mut phi = vec![0.0; m];
    for (i, p) in phi.iter_mut().enumerate() {
        let others: Vec<usize> = (0..m).filter(|&j| j != i).collect();
        for pick in 0..(1usize << others.len()) {
            let s: Vec<usize> = others
                .iter()
                .enumerate()
                .filter(|(t, _)| pick >> t & 1 == 1)
                .map(|(_, &j)| j)
                .collect();
            let mut with_i = s.clone();
            with_i.push(i);
            let coef = factorial(s.len()) * factorial(m - s.len() - 1) / factorial(m);
            *p += coef * (value(&with_i) - value(&s));
        }
    }
    (value(&[]), phi)
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
