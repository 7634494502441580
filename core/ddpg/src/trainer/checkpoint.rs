//! Checkpoints of a training run: everything needed to continue it exactly, in one
//! safetensors file tagged [`CHECKPOINT_FORMAT`]. The tensors hold the networks, their targets,
//! the Adam moments, the best actor and the replay buffer; everything else (counters, the RNG
//! position, the episode so far, running statistics, the learning curve) is one serde struct,
//! [`RunState`], stored as JSON under `__metadata__["state"]` (floats round-trip exactly), with
//! the configuration as TOML under `config`.

use super::{
    normalize, Best, CheckpointProblem, CurvePoint, TrainError, Trainer, CHECKPOINT_FORMAT, OBS_DIM,
};
use crate::agent::Agent;
use crate::config::{Config, NoiseKind};
use crate::noise::Noise;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rlshap_nn::tensor_file::{TensorReader, TensorResult, TensorWriter};
use rlshap_nn::{Adam, Grads, Mlp};
use rlshap_sim::{Env, EnvConfig};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The previous format (positional `counters`/`scalars` tensors, RNG packed by hand).
const CHECKPOINT_FORMAT_V1: &str = "rlshap-ddpg-checkpoint-v1";

/// A run's state apart from its tensors and configuration, by name.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RunState {
    pub seed: u64,
    /// Environment steps taken.
    pub step: u64,
    /// Training episodes completed.
    pub episodes: u64,
    /// Environment resets so far (the environment is rebuilt by replaying them).
    pub resets: u64,
    pub replay_head: usize,
    pub replay_len: usize,
    /// Adam step counts of the actor and the critic.
    pub actor_adam_steps: u64,
    pub critic_adam_steps: u64,
    /// The run's one random stream (seed, stream and word position).
    pub rng: ChaCha8Rng,
    /// The current episode's actions (replayed after the resets).
    pub episode_actions: Vec<f64>,
    /// The observation they lead to (checked after the replay).
    pub obs_raw: [f64; 8],
    pub episode_return: f64,
    /// The OU noise's state (unused with Gaussian noise).
    pub noise_state: f64,
    pub recent_returns: Vec<f64>,
    /// Sums of critic loss and actor loss, and the number of updates, since the last
    /// evaluation.
    pub stat_sums: [f64; 3],
    pub elapsed_s: f64,
    pub curve: Vec<CurvePoint>,
    /// Step and evaluation of the best actor (its weights are the `best.*` tensors).
    pub best: Option<BestInfo>,
}

/// Which actor was best, and how it did.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BestInfo {
    pub step: u64,
    pub eval_mean_return: f64,
}

impl Trainer {
    /// Writes everything needed to continue the run exactly: networks, targets, Adam state,
    /// replay buffer, RNG position, the environment's episode so far, noise state, curve.
    pub fn save_checkpoint(&self, path: &Path) -> Result<(), TrainError> {
        let err = |problem: CheckpointProblem| TrainError::Checkpoint {
            path: path.to_path_buf(),
            problem,
        };
        if !self.agent.is_finite() {
            return Err(err(CheckpointProblem::Invalid(
                "networks are not finite; checkpoint not written".into(),
            )));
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
        }
        let rb = &self.buffer;
        w.f32("replay.obs", &[rb.len, OBS_DIM], &rb.obs);
        w.f32("replay.next_obs", &[rb.len, OBS_DIM], &rb.next_obs);
        w.f32("replay.act", &[rb.len], &rb.act);
        w.f32("replay.rew", &[rb.len], &rb.rew);
        w.f32("replay.done", &[rb.len], &rb.done);
        let state = RunState {
            seed: self.seed,
            step: self.step,
            episodes: self.episodes,
            resets: self.resets,
            replay_head: rb.head,
            replay_len: rb.len,
            actor_adam_steps: a.actor_opt.t,
            critic_adam_steps: a.critic_opt.t,
            rng: self.rng.clone(),
            episode_actions: self.episode_actions.clone(),
            obs_raw: self.obs.raw,
            episode_return: self.episode_return,
            noise_state: self.noise.state,
            recent_returns: self.recent_returns.iter().copied().collect(),
            stat_sums: self.stat_sums,
            elapsed_s: self.elapsed_s,
            curve: self.curve.clone(),
            best: self.best.as_ref().map(|b| BestInfo {
                step: b.step,
                eval_mean_return: b.eval_mean_return,
            }),
        };
        w.metadata.insert("format".into(), CHECKPOINT_FORMAT.into());
        w.metadata.insert("config".into(), self.cfg.to_toml());
        w.metadata.insert(
            "state".into(),
            serde_json::to_string(&state).map_err(|e| err(CheckpointProblem::State(e)))?,
        );
        let bytes = w.serialize().map_err(|e| err(e.into()))?;
        rlshap_nn::model::write_atomic(path, &bytes).map_err(|e| err(e.into()))
    }

    /// Restores a run from a checkpoint. The configuration is the checkpoint's own.
    pub fn load_checkpoint(path: &Path) -> Result<Self, TrainError> {
        let err = |problem: CheckpointProblem| TrainError::Checkpoint {
            path: path.to_path_buf(),
            problem,
        };
        let invalid = |m: String| err(CheckpointProblem::Invalid(m));
        let bytes = std::fs::read(path).map_err(|e| err(e.into()))?;
        let r = TensorReader::parse(&bytes).map_err(|e| err(e.into()))?;
        let meta = |k: &str| {
            r.metadata
                .get(k)
                .cloned()
                .ok_or_else(|| invalid(format!("metadata key '{k}' is missing")))
        };
        let fmt = meta("format")?;
        if fmt == CHECKPOINT_FORMAT_V1 {
            return Err(invalid(format!(
                "a checkpoint of an older version ({CHECKPOINT_FORMAT_V1}); this version reads \
                 {CHECKPOINT_FORMAT}: start the run again"
            )));
        }
        if fmt != CHECKPOINT_FORMAT {
            return Err(invalid(format!(
                "format '{fmt}' is not a training checkpoint ({CHECKPOINT_FORMAT})"
            )));
        }
        let cfg =
            Config::from_toml(&meta("config")?).map_err(|e| err(CheckpointProblem::Config(e)))?;
        let st: RunState =
            serde_json::from_str(&meta("state")?).map_err(|e| err(CheckpointProblem::State(e)))?;
        // Shapes come from a fresh agent built from the config.
        let mut tmp_rng = ChaCha8Rng::seed_from_u64(0);
        let fresh = Agent::new(OBS_DIM, &cfg.agent, &mut tmp_rng);
        let mlp = |name: &str, like: &Mlp<f32>| get_mlp(&r, name, like).map_err(|e| err(e.into()));
        let actor = mlp("actor", &fresh.actor)?;
        let critic = mlp("critic", &fresh.critic)?;
        let actor_target = mlp("actor_target", &fresh.actor)?;
        let critic_target = mlp("critic_target", &fresh.critic)?;
        let grads =
            |name: &str, like: &Mlp<f32>| get_grads(&r, name, like).map_err(|e| err(e.into()));
        let mut ao = Adam::new(&actor, cfg.agent.actor_lr);
        ao.m = grads("actor_opt.m", &actor)?;
        ao.v = grads("actor_opt.v", &actor)?;
        ao.t = st.actor_adam_steps;
        let mut co = Adam::new(&critic, cfg.agent.critic_lr);
        co.m = grads("critic_opt.m", &critic)?;
        co.v = grads("critic_opt.v", &critic)?;
        co.t = st.critic_adam_steps;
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
            return Err(invalid("networks contain NaN or infinity".into()));
        }

        let mut t = Trainer::with_agent(cfg, st.seed, agent, st.rng);
        let (len, head) = (st.replay_len, st.replay_head);
        if len > t.buffer.capacity || head >= t.buffer.capacity.max(1) {
            return Err(invalid(format!(
                "replay buffer counters {head}/{len} out of range"
            )));
        }
        let f32s = |name: &str, shape: &[usize]| {
            r.f32(name, Some(shape))
                .map(|(_, v)| v)
                .map_err(|e| err(e.into()))
        };
        let rb = &mut t.buffer;
        rb.obs = f32s("replay.obs", &[len, OBS_DIM])?;
        rb.next_obs = f32s("replay.next_obs", &[len, OBS_DIM])?;
        rb.act = f32s("replay.act", &[len])?;
        rb.rew = f32s("replay.rew", &[len])?;
        rb.done = f32s("replay.done", &[len])?;
        rb.len = len;
        rb.head = head;
        t.step = st.step;
        t.episodes = st.episodes;
        // Rebuild the environment: the same resets, then the current episode's actions.
        let mut env = Env::random(st.seed, EnvConfig::default());
        let mut obs = env.reset();
        for _ in 1..st.resets {
            obs = env.reset();
        }
        for &a in &st.episode_actions {
            obs = env.step(a).obs;
        }
        if st.obs_raw != obs.raw {
            return Err(invalid(
                "environment replay does not reproduce the stored state".into(),
            ));
        }
        t.env = env;
        t.obs = obs;
        normalize(&t.obs, &mut t.obs_norm);
        t.resets = st.resets;
        t.episode_actions = st.episode_actions;
        t.recent_returns = st.recent_returns.into_iter().collect();
        t.episode_return = st.episode_return;
        t.noise = Noise::new(t.cfg.noise.kind, t.cfg.noise.theta);
        if t.cfg.noise.kind == NoiseKind::Ou {
            t.noise.state = st.noise_state;
        }
        t.stat_sums = st.stat_sums;
        t.elapsed_s = st.elapsed_s;
        t.curve = st.curve;
        if let Some(b) = st.best {
            t.best = Some(Best {
                step: b.step,
                eval_mean_return: b.eval_mean_return,
                actor: mlp("best", &t.agent.actor)?,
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

fn get_mlp(r: &TensorReader<'_>, prefix: &str, like: &Mlp<f32>) -> TensorResult<Mlp<f32>> {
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

fn get_grads(r: &TensorReader<'_>, prefix: &str, like: &Mlp<f32>) -> TensorResult<Grads<f32>> {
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
