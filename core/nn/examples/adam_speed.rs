//! Time of one Adam step with the fused soft target update on a critic-sized network
//! (8-256-256-1), min over repetitions: `cargo run --release -p rlshap-nn --example adam_speed`.

use rand::SeedableRng;
use rlshap_nn::{Activation, Adam, Grads, Mlp};
use std::time::Instant;
fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut net: Mlp<f32> = Mlp::init(
        &[8, 256, 256, 1],
        Activation::Relu,
        Activation::Identity,
        3e-3,
        &mut rng,
    );
    let mut tgt = net.clone();
    let mut g = Grads::zeros_like(&net);
    for (k, w) in g.weight.iter_mut().flatten().enumerate() {
        *w = (k as f32 * 0.37).sin() * 1e-3;
    }
    let mut opt = Adam::new(&net, 1e-3);
    let mut best = f64::INFINITY;
    for _ in 0..200 {
        let t = Instant::now();
        for _ in 0..10 {
            opt.step_with_target(&mut net, &g, &mut tgt, 0.001);
        }
        best = best.min(t.elapsed().as_secs_f64() / 10.0);
    }
    println!(
        "adam+target step (critic {} params): {:.1} us, {:.2} ns/param",
        net.n_params(),
        best * 1e6,
        best * 1e9 / net.n_params() as f64
    );
}
