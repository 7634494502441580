//! Backward passes against central finite differences (f64, relative error ≤ 1e-6): the DDPG
//! actor (ReLU, tanh output), the critic (ReLU, identity output, MSE loss) and the actor
//! gradient through the critic's action input. Numeric derivatives use the fourth-order
//! central stencil `(−f(x+2h) + 8f(x+h) − 8f(x−h) + f(x−2h)) / 12h`.

#![allow(clippy::unwrap_used)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_nn::{Activation, Grads, Mlp, Workspace};

const H: f64 = 1e-4;
const TOL: f64 = 1e-6;

/// Fourth-order central difference of `f` at 0.
fn stencil(f: impl Fn(f64) -> f64) -> f64 {
    (-f(2.0 * H) + 8.0 * f(H) - 8.0 * f(-H) + f(-2.0 * H)) / (12.0 * H)
}

fn rel_err(a: f64, n: f64) -> f64 {
    (a - n).abs() / a.abs().max(n.abs()).max(1e-6)
}

/// Checks every parameter gradient of `net` for `loss(net)`, given analytic `g`.
fn check_params(net: &Mlp<f64>, g: &Grads<f64>, loss: &dyn Fn(&Mlp<f64>) -> f64) -> usize {
    let mut checked = 0;
    for li in 0..net.layers.len() {
        for j in 0..net.layers[li].weight.len() {
            let num = stencil(|h| {
                let mut p = net.clone();
                p.layers[li].weight.as_mut_slice()[j] += h;
                loss(&p)
            });
            let e = rel_err(g.weight[li][j], num);
            assert!(
                e <= TOL,
                "layer {li} weight {j}: analytic {} numeric {num} rel {e}",
                g.weight[li][j]
            );
            checked += 1;
        }
        for j in 0..net.layers[li].bias.len() {
            let num = stencil(|h| {
                let mut p = net.clone();
                p.layers[li].bias[j] += h;
                loss(&p)
            });
            let e = rel_err(g.bias[li][j], num);
            assert!(
                e <= TOL,
                "layer {li} bias {j}: analytic {} numeric {num} rel {e}",
                g.bias[li][j]
            );
            checked += 1;
        }
    }
    checked
}

fn batch(rng: &mut ChaCha8Rng, rows: usize, cols: usize) -> Vec<f64> {
    (0..rows * cols)
        .map(|_| rng.random_range(-1.0..1.5))
        .collect()
}

#[test]
fn actor_gradients_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let net: Mlp<f64> = Mlp::init(
        &[7, 12, 10, 1],
        Activation::Relu,
        Activation::Tanh,
        0.5,
        &mut rng,
    );
    let rows = 6;
    let x = batch(&mut rng, rows, 7);
    let c: Vec<f64> = (0..rows).map(|_| rng.random_range(-1.0..1.0)).collect();
    // loss = Σ c_r · y_r
    let loss = |n: &Mlp<f64>| {
        n.forward_batch(&x, rows)
            .iter()
            .zip(&c)
            .map(|(y, c)| y * c)
            .sum::<f64>()
    };
    let mut ws = Workspace::new(&net, 8);
    net.forward_ws(&mut ws, &x, rows);
    let mut g = Grads::zeros_like(&net);
    net.backward(&mut ws, &c, Some(&mut g), true);
    let n = check_params(&net, &g, &loss);
    assert_eq!(n, net.n_params());
    // Input gradient.
    let gin = ws.input_grad().to_vec();
    for j in 0..x.len() {
        let num = stencil(|h| {
            let mut xp = x.clone();
            xp[j] += h;
            net.forward_batch(&xp, rows)
                .iter()
                .zip(&c)
                .map(|(y, c)| y * c)
                .sum::<f64>()
        });
        assert!(
            rel_err(gin[j], num) <= TOL,
            "input {j}: {} vs {num}",
            gin[j]
        );
    }
}

#[test]
fn critic_mse_gradients_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let net: Mlp<f64> = Mlp::init(
        &[8, 12, 10, 1],
        Activation::Relu,
        Activation::Identity,
        0.5,
        &mut rng,
    );
    let rows = 5;
    let x = batch(&mut rng, rows, 8);
    let target: Vec<f64> = (0..rows).map(|_| rng.random_range(-3.0..3.0)).collect();
    let loss = |n: &Mlp<f64>| {
        n.forward_batch(&x, rows)
            .iter()
            .zip(&target)
            .map(|(q, y)| (q - y) * (q - y))
            .sum::<f64>()
            / rows as f64
    };
    let mut ws = Workspace::new(&net, rows);
    let q = net.forward_ws(&mut ws, &x, rows).to_vec();
    let d: Vec<f64> = q
        .iter()
        .zip(&target)
        .map(|(q, y)| 2.0 * (q - y) / rows as f64)
        .collect();
    let mut g = Grads::zeros_like(&net);
    net.backward(&mut ws, &d, Some(&mut g), false);
    assert_eq!(check_params(&net, &g, &loss), net.n_params());
}

#[test]
fn actor_gradient_through_critic_matches_finite_differences() {
    // L(θ) = −mean_r Q([s_r, μθ(s_r)]): the DDPG actor loss.
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let actor: Mlp<f64> = Mlp::init(
        &[7, 10, 9, 1],
        Activation::Relu,
        Activation::Tanh,
        0.5,
        &mut rng,
    );
    let critic: Mlp<f64> = Mlp::init(
        &[8, 11, 10, 1],
        Activation::Relu,
        Activation::Identity,
        0.5,
        &mut rng,
    );
    let rows = 4;
    let s = batch(&mut rng, rows, 7);
    let sa = |a: &[f64]| -> Vec<f64> {
        (0..rows)
            .flat_map(|r| s[r * 7..r * 7 + 7].iter().copied().chain([a[r]]))
            .collect()
    };
    let loss = |n: &Mlp<f64>| {
        -critic
            .forward_batch(&sa(&n.forward_batch(&s, rows)), rows)
            .iter()
            .sum::<f64>()
            / rows as f64
    };
    let mut wa = Workspace::new(&actor, rows);
    let mut wc = Workspace::new(&critic, rows);
    let a = actor.forward_ws(&mut wa, &s, rows).to_vec();
    critic.forward_ws(&mut wc, &sa(&a), rows);
    let dq = vec![-1.0 / rows as f64; rows];
    critic.backward(&mut wc, &dq, None, true);
    let da: Vec<f64> = wc.input_grad().chunks_exact(8).map(|r| r[7]).collect();
    let mut g = Grads::zeros_like(&actor);
    actor.backward(&mut wa, &da, Some(&mut g), false);
    assert_eq!(check_params(&actor, &g, &loss), actor.n_params());
}

#[test]
fn partial_backward_matches_separate_passes() {
    // Parameter gradients over the first rows of a stacked batch equal those of a backward
    // pass on those rows alone; the input gradient of the other rows equals theirs alone.
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let net: Mlp<f64> = Mlp::init(
        &[8, 12, 10, 1],
        Activation::Relu,
        Activation::Identity,
        0.5,
        &mut rng,
    );
    let (top, bottom) = (3, 4);
    let x = batch(&mut rng, top + bottom, 8);
    let d: Vec<f64> = (0..top + bottom)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let mut ws = Workspace::new(&net, top + bottom);
    net.forward_ws(&mut ws, &x, top + bottom);
    let mut g = Grads::zeros_like(&net);
    net.backward_partial(&mut ws, &d, Some((&mut g, top)), true);
    let gin = ws.input_grad().to_vec();

    let mut ws1 = Workspace::new(&net, top);
    net.forward_ws(&mut ws1, &x[..top * 8], top);
    let mut g1 = Grads::zeros_like(&net);
    net.backward(&mut ws1, &d[..top], Some(&mut g1), false);
    for (a, b) in g.weight.iter().flatten().zip(g1.weight.iter().flatten()) {
        assert!((a - b).abs() < 1e-14);
    }
    for (a, b) in g.bias.iter().flatten().zip(g1.bias.iter().flatten()) {
        assert!((a - b).abs() < 1e-14);
    }
    let mut ws2 = Workspace::new(&net, bottom);
    net.forward_ws(&mut ws2, &x[top * 8..], bottom);
    net.backward(&mut ws2, &d[top..], None, true);
    for (a, b) in gin[top * 8..].iter().zip(ws2.input_grad()) {
        assert!((a - b).abs() < 1e-14);
    }
    // One input column of the bottom rows (the critic's ∂Q/∂a) equals that column of the
    // full input gradient.
    for col in [0, 7] {
        let mut da = vec![0.0; bottom];
        net.input_grad_col(&ws, col, top, &mut da);
        for (r, v) in da.iter().enumerate() {
            assert!((v - gin[(top + r) * 8 + col]).abs() < 1e-14);
        }
    }
}
