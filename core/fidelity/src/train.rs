//! Training of the amortized explainer's network: regression of the exact Shapley values on
//! `[x, f(x)]`, with the loss taken after the additive projection (so the network learns what
//! the explainer outputs), Adam with a cosine learning-rate decay, mini-batches in a seeded
//! order. Single-threaded and seeded: the same data and seed give the same weights.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rlshap_nn::{Activation, Adam, Grads, Mlp, Workspace};

/// Settings of [`train_regression`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    pub activation: Activation,
    pub epochs: usize,
    pub batch: usize,
    /// Initial learning rate, decayed by a cosine to `lr_final`.
    pub lr: f64,
    pub lr_final: f64,
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            hidden: vec![128, 128],
            activation: Activation::Tanh,
            epochs: 300,
            batch: 128,
            lr: 2e-3,
            lr_final: 2e-5,
            seed: 0,
        }
    }
}

impl TrainConfig {
    /// One line for the file's provenance.
    pub fn describe(&self) -> String {
        format!(
            "hidden {:?} {}, {} epochs, batch {}, Adam lr {:e} → {:e} (cosine), seed {}",
            self.hidden,
            self.activation.name(),
            self.epochs,
            self.batch,
            self.lr,
            self.lr_final,
            self.seed
        )
    }
}

/// What training reached.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// Root-mean-square error of the projected prediction over the training set's player
    /// values after the last epoch.
    pub final_rmse: f64,
    /// The same per epoch.
    pub curve: Vec<f64>,
}

/// Fits `n_in → hidden → m` to `targets` (`[N, m]`) from `inputs` (`[N, n_in]`), the error
/// measured after the projection `o_i + (residual − Σ_players o)/n_players` over the players
/// (`masks`, `[N, m]`) and 0 elsewhere. `progress(epoch, rmse)` after every epoch.
#[allow(clippy::too_many_arguments)]
pub fn train_regression(
    n_in: usize,
    m: usize,
    inputs: &[f32],
    targets: &[f64],
    masks: &[bool],
    residual: &[f64],
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(Mlp<f32>, TrainReport), String> {
    let n = residual.len();
    if n == 0 || inputs.len() != n * n_in || targets.len() != n * m || masks.len() != n * m {
        return Err("training data of inconsistent sizes".into());
    }
    if m > 64 {
        return Err(format!("{m} outputs: at most 64 features"));
    }
    if cfg.batch == 0 || cfg.epochs == 0 || cfg.hidden.contains(&0) {
        return Err(format!("training settings: {}", cfg.describe()));
    }
    if !(cfg.lr.is_finite() && cfg.lr > 0.0 && cfg.lr_final.is_finite() && cfg.lr_final > 0.0) {
        return Err(format!("learning rates: {}", cfg.describe()));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut sizes = vec![n_in];
    sizes.extend_from_slice(&cfg.hidden);
    sizes.push(m);
    let mut net: Mlp<f32> = Mlp::init(&sizes, cfg.activation, Activation::Identity, 0.01, &mut rng);
    let mut adam = Adam::new(&net, cfg.lr);
    let mut grads = Grads::zeros_like(&net);
    let batch = cfg.batch.min(n);
    let mut ws = Workspace::new(&net, batch);
    let mut order: Vec<usize> = (0..n).collect();
    let mut xb = vec![0f32; batch * n_in];
    let mut d_out = vec![0f32; batch * m];
    let steps_per_epoch = n.div_ceil(batch);
    let total = (cfg.epochs * steps_per_epoch) as f64;
    let mut curve = Vec::with_capacity(cfg.epochs);
    let mut step = 0usize;
    for epoch in 0..cfg.epochs {
        order.shuffle(&mut rng);
        let (mut sq, mut cnt) = (0.0f64, 0usize);
        for chunk in order.chunks(batch) {
            let rows = chunk.len();
            for (r, &i) in chunk.iter().enumerate() {
                xb[r * n_in..(r + 1) * n_in].copy_from_slice(&inputs[i * n_in..(i + 1) * n_in]);
            }
            let out = net.forward_ws(&mut ws, &xb, rows).to_vec();
            for (r, &i) in chunk.iter().enumerate() {
                let o = &out[r * m..(r + 1) * m];
                let mask = &masks[i * m..(i + 1) * m];
                let t = &targets[i * m..(i + 1) * m];
                let d = &mut d_out[r * m..(r + 1) * m];
                let np = mask.iter().filter(|&&a| a).count();
                d.fill(0.0);
                if np == 0 {
                    continue;
                }
                let s: f64 = (0..m).filter(|&j| mask[j]).map(|j| f64::from(o[j])).sum();
                let shift = (residual[i] - s) / np as f64;
                // e_j = φ̂_j − φ*_j over the players; dL/do_j = e_j − mean(e) (the projection
                // is symmetric), scaled for the batch mean of Σ e².
                let mut e = [0f64; 64];
                let mut mean = 0.0;
                for j in 0..m.min(64) {
                    if mask[j] {
                        e[j] = f64::from(o[j]) + shift - t[j];
                        mean += e[j];
                        sq += e[j] * e[j];
                        cnt += 1;
                    }
                }
                mean /= np as f64;
                for j in 0..m.min(64) {
                    if mask[j] {
                        d[j] = (2.0 * (e[j] - mean) / rows as f64) as f32;
                    }
                }
            }
            net.backward(&mut ws, &d_out[..rows * m], Some(&mut grads), false);
            let progress_share = step as f64 / total;
            adam.lr = cfg.lr_final
                + 0.5
                    * (cfg.lr - cfg.lr_final)
                    * (1.0 + (std::f64::consts::PI * progress_share).cos());
            adam.step(&mut net, &grads);
            step += 1;
        }
        let rmse = (sq / cnt.max(1) as f64).sqrt();
        if !rmse.is_finite() || !net.is_finite() {
            return Err(format!("training diverged at epoch {epoch} (rmse {rmse})"));
        }
        curve.push(rmse);
        progress(epoch, rmse);
    }
    Ok((
        net,
        TrainReport {
            final_rmse: curve.last().copied().unwrap_or(f64::NAN),
            curve,
        },
    ))
}
