//! Checkpoints of a training run: everything needed to continue it exactly (networks,
//! targets, Adam state, replay buffer, RNG position, the environment's episode so far, noise
//! state, curve) in one safetensors file tagged [`CHECKPOINT_FORMAT`].

use super::{normalize, Best, TrainError, Trainer, CHECKPOINT_FORMAT, OBS_DIM};
use crate::agent::Agent;
use crate::config::{Config, NoiseKind};
use crate::noise::Noise;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rlshap_nn::tensor_file::{TensorReader, TensorWriter};
use rlshap_nn::{Adam, Grads, Mlp};
use rlshap_sim::{Env, EnvConfig};
use std::path::Path;

impl Trainer {
    /// Writes everything needed to continue the run exactly: networks, targets, Adam state,
    /// replay buffer, RNG position, the environment's episode so far, noise state, curve.
    pub fn save_checkpoint(&self, path: &Path) -> Result<(), TrainError> {
        let err = |problem: String| TrainError::Checkpoint {
            path: path.to_path_buf(),
            problem,
        };
        if !self.agent.is_finite() {
            return Err(err("networks are not finite; checkpoint not written".into()));
        }
        let mut w = TensorWriter::new();
        let a = &self.agent;
        put_mlp(&mut w, "actor", &a.actor);
        put_mlp(&mut w, "critic", &a.critic);
        put_mlp(&mut w, "actor_target", &a.actor_target);
        put_mlp(&mut w, "critic_target", &a.critic_target);
        put_grads(&mut w, "actor_opt.m", &a.actor_opt.m, &a.actor);
        put_grads(&mut w, "actor_opt.v", &a.actor_opt.v, &a.actor);
        put_grads(&mut w, "critic_opt.m", &a.critic_opt.m, &a.critic);
        put_grads(&mut w, "critic_opt.v", &a.critic_opt.v, &a.critic);
        if let Some(b) = &self.best {
            put_mlp(&mut w, "best", &b.actor);
            w.f64("best.info", &[2], &[b.step as f64, b.eval_mean_return]);
        }
        let rb = &self.buffer;
        w.f32("replay.obs", &[rb.len, OBS_DIM], &rb.obs);
        w.f32("replay.next_obs", &[rb.len, OBS_DIM], &rb.next_obs);
        w.f32("replay.act", &[rb.len], &rb.act);
        w.f32("replay.rew", &[rb.len], &rb.rew);
        w.f32("replay.done", &[rb.len], &rb.done);
        let seed = self.rng.get_seed();
        let mut rs = [0u64; 7];
        for (i, c) in seed.chunks_exact(8).enumerate() {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            rs[i] = u64::from_le_bytes(b);
        }
        rs[4] = self.rng.get_stream();
        let wp = self.rng.get_word_pos();
        rs[5] = wp as u64;
        rs[6] = (wp >> 64) as u64;
        w.u64("rng.state", &[7], &rs);
        w.u64(
            "counters",
            &[8],
            &[
                self.step,
                self.episodes,
                self.resets,
                rb.head as u64,
                rb.len as u64,
                a.actor_opt.t,
                a.critic_opt.t,
                self.curve.len() as u64,
            ],
        );
        w.f64(
            "env.episode_actions",
            &[self.episode_actions.len()],
            &self.episode_actions,
        );
        w.f64("env.obs_raw", &[8], &self.obs.raw);
        let rr: Vec<f64> = self.recent_returns.iter().copied().collect();
        w.f64("train.recent_returns", &[rr.len()], &rr);
        w.f64(
            "train.scalars",
            &[6],
            &[
                self.episode_return,
                self.noise.state,
                self.stat_sums[0],
                self.stat_sums[1],
                self.stat_sums[2],
                self.elapsed_s,
            ],
        );
        w.metadata.insert("format".into(), CHECKPOINT_FORMAT.into());
        w.metadata.insert("config".into(), self.cfg.to_toml());
        w.metadata.insert("seed".into(), self.seed.to_string());
        w.metadata.insert("step".into(), self.step.to_string());
        w.metadata.insert(
            "curve".into(),
            serde_json::to_string(&self.curve).map_err(|e| err(e.to_string()))?,
        );
        let bytes = w.serialize().map_err(err)?;
        rlshap_nn::model::write_atomic(path, &bytes).map_err(err)
    }

    /// Restores a run from a checkpoint. The configuration is the checkpoint's own.
    pub fn load_checkpoint(path: &Path) -> Result<Self, TrainError> {
        let err = |problem: String| TrainError::Checkpoint {
            path: path.to_path_buf(),
            problem,
        };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        let r = TensorReader::parse(&bytes).map_err(err)?;
        let meta = |k: &str| {
            r.metadata
                .get(k)
                .cloned()
                .ok_or_else(|| err(format!("metadata key '{k}' is missing")))
        };
        let fmt = meta("format")?;
        if fmt != CHECKPOINT_FORMAT {
            return Err(err(format!(
                "format '{fmt}' is not a training checkpoint ({CHECKPOINT_FORMAT})"
            )));
        }
        let cfg =
            Config::from_toml(&meta("config")?).map_err(|e| err(format!("stored config: {e}")))?;
        let seed: u64 = meta("seed")?
            .parse()
            .map_err(|e| err(format!("seed: {e}")))?;
        // Shapes come from a fresh agent built from the config.
        let mut tmp_rng = ChaCha8Rng::seed_from_u64(0);
        let fresh = Agent::new(OBS_DIM, &cfg.agent, &mut tmp_rng);
        let actor = get_mlp(&r, "actor", &fresh.actor).map_err(err)?;
        let critic = get_mlp(&r, "critic", &fresh.critic).map_err(err)?;
        let actor_target = get_mlp(&r, "actor_target", &fresh.actor).map_err(err)?;
        let critic_target = get_mlp(&r, "critic_target", &fresh.critic).map_err(err)?;
        let c = r.u64("counters", Some(&[8])).map_err(err)?.1;
        let mut ao = Adam::new(&actor, cfg.agent.actor_lr);
        ao.m = get_grads(&r, "actor_opt.m", &actor).map_err(err)?;
        ao.v = get_grads(&r, "actor_opt.v", &actor).map_err(err)?;
        ao.t = c[5];
        let mut co = Adam::new(&critic, cfg.agent.critic_lr);
        co.m = get_grads(&r, "critic_opt.m", &critic).map_err(err)?;
        co.v = get_grads(&r, "critic_opt.v", &critic).map_err(err)?;
        co.t = c[6];
        let agent = Agent::from_parts(
            OBS_DIM,
            &cfg.agent,
            actor,
            critic,
            actor_target,
            critic_target,
            Some((ao, co)),
        );
        if !agent.is_finite() {
            return Err(err("networks contain NaN or infinity".into()));
        }
        let rs = r.u64("rng.state", Some(&[7])).map_err(err)?.1;
        let mut seed_bytes = [0u8; 32];
        for i in 0..4 {
            seed_bytes[i * 8..(i + 1) * 8].copy_from_slice(&rs[i].to_le_bytes());
        }
        let mut rng = ChaCha8Rng::from_seed(seed_bytes);
        rng.set_stream(rs[4]);
        rng.set_word_pos((rs[5] as u128) | ((rs[6] as u128) << 64));

        let mut t = Trainer::with_agent(cfg, seed, agent, rng);
        let (len, head) = (c[4] as usize, c[3] as usize);
        if len > t.buffer.capacity || head >= t.buffer.capacity.max(1) {
            return Err(err(format!(
                "replay buffer counters {head}/{len} out of range"
            )));
        }
        let rb = &mut t.buffer;
        rb.obs = r.f32("replay.obs", Some(&[len, OBS_DIM])).map_err(err)?.1;
        rb.next_obs = r
            .f32("replay.next_obs", Some(&[len, OBS_DIM]))
            .map_err(err)?
            .1;
        rb.act = r.f32("replay.act", Some(&[len])).map_err(err)?.1;
        rb.rew = r.f32("replay.rew", Some(&[len])).map_err(err)?.1;
        rb.done = r.f32("replay.done", Some(&[len])).map_err(err)?.1;
        rb.len = len;
        rb.head = head;
        t.step = c[0];
        t.episodes = c[1];
        // Rebuild the environment: the same resets, then the current episode's actions.
        let resets = c[2];
        let actions = r.f64("env.episode_actions", None).map_err(err)?.1;
        let mut env = Env::random(seed, EnvConfig::default());
        let mut obs = env.reset();
        for _ in 1..resets {
            obs = env.reset();
        }
        for &a in &actions {
            obs = env.step(a).obs;
        }
        let stored = r.f64("env.obs_raw", Some(&[8])).map_err(err)?.1;
        if stored.as_slice() != obs.raw.as_slice() {
            return Err(err(
                "environment replay does not reproduce the stored state".into(),
            ));
        }
        t.env = env;
        t.obs = obs;
        normalize(&t.obs, &mut t.obs_norm);
        t.resets = resets;
        t.episode_actions = actions;
        t.recent_returns = r
            .f64("train.recent_returns", None)
            .map_err(err)?
            .1
            .into_iter()
            .collect();
        let sc = r.f64("train.scalars", Some(&[6])).map_err(err)?.1;
        t.episode_return = sc[0];
        t.noise = Noise::new(t.cfg.noise.kind, t.cfg.noise.theta);
        if t.cfg.noise.kind == NoiseKind::Ou {
            t.noise.state = sc[1];
        }
        t.stat_sums = [sc[2], sc[3], sc[4]];
        t.elapsed_s = sc[5];
        t.curve = serde_json::from_str(&meta("curve")?).map_err(|e| err(format!("curve: {e}")))?;
        if r.has("best.info") {
            let info = r.f64("best.info", Some(&[2])).map_err(err)?.1;
            t.best = Some(Best {
                step: info[0] as u64,
                eval_mean_return: info[1],
                actor: get_mlp(&r, "best", &t.agent.actor).map_err(err)?,
            });
        }
        Ok(t)
    }
}

fn put_mlp(w: &mut TensorWriter, prefix: &str, m: &Mlp<f32>) {
    for (i, l) in m.layers.iter().enumerate() {
        // Raw storage: row-major [in, out].
        w.f32(
            &format!("{prefix}.{i}.weight"),
            &[l.n_in(), l.n_out()],
            l.weight.as_slice(),
        );
        w.f32(
            &format!("{prefix}.{i}.bias"),
            &[l.n_out()],
            l.bias.as_slice(),
        );
    }
}

fn get_mlp(r: &TensorReader<'_>, prefix: &str, like: &Mlp<f32>) -> Result<Mlp<f32>, String> {
    let mut m = like.clone();
    for (i, l) in m.layers.iter_mut().enumerate() {
        let (n_in, n_out) = (l.n_in(), l.n_out());
        let w = r
            .f32(&format!("{prefix}.{i}.weight"), Some(&[n_in, n_out]))?
            .1;
        let b = r.f32(&format!("{prefix}.{i}.bias"), Some(&[n_out]))?.1;
        l.weight.as_mut_slice().copy_from_slice(&w);
        l.bias.as_mut_slice().copy_from_slice(&b);
    }
    Ok(m)
}

fn put_grads(w: &mut TensorWriter, prefix: &str, g: &Grads<f32>, like: &Mlp<f32>) {
    for (i, l) in like.layers.iter().enumerate() {
        w.f32(
            &format!("{prefix}.{i}.weight"),
            &[l.n_in(), l.n_out()],
            &g.weight[i],
        );
        w.f32(&format!("{prefix}.{i}.bias"), &[l.n_out()], &g.bias[i]);
    }
}

fn get_grads(r: &TensorReader<'_>, prefix: &str, like: &Mlp<f32>) -> Result<Grads<f32>, String> {
    let mut g = Grads::zeros_like(like);
    for (i, l) in like.layers.iter().enumerate() {
        g.weight[i] = r
            .f32(
                &format!("{prefix}.{i}.weight"),
                Some(&[l.n_in(), l.n_out()]),
            )?
            .1;
        g.bias[i] = r.f32(&format!("{prefix}.{i}.bias"), Some(&[l.n_out()]))?.1;
    }
    Ok(g)
}
