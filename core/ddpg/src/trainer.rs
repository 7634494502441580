//! The training loop on random tracks (a new track at every reset, as the original
//! `StochasticTrack`), periodic evaluation, checkpoints and the model export.
//!
//! Everything random comes from one ChaCha8 stream seeded with the run's seed (network
//! initialisation, warm-up actions, exploration noise, minibatch sampling); the training
//! tracks come from the environment's own generator seeded with the same seed. There is no
//! wall clock in the learning logic: [`Trainer::elapsed_s`] is only recorded, set by the
//! caller. Same seed and configuration give bit-identical weights on the same machine, and a
//! run resumed from a checkpoint continues exactly as if it had not stopped.

use crate::agent::{Agent, UpdateStats};
use crate::config::{Config, ExportChoice};
use crate::eval::{evaluate_random, EvalReport};
use crate::noise::Noise;
use crate::replay::{Batch, ReplayBuffer};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rlshap_nn::{ActorModel, Background, Mlp};
use rlshap_sim::{Env, EnvConfig, Observation, ACTOR_FEATURES};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

mod checkpoint;

/// Number of actor inputs (the paper's seven features).
pub const OBS_DIM: usize = ACTOR_FEATURES.len();
/// Format tag of checkpoint files.
pub const CHECKPOINT_FORMAT: &str = "rlshap-ddpg-checkpoint-v2";
const RECENT: usize = 10;

/// A training failure.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("non-finite {what} at step {step}; training stopped (the last checkpoint is kept)")]
    NonFinite { step: u64, what: &'static str },
    #[error("{}: {problem}", path.display())]
    Checkpoint {
        path: PathBuf,
        #[source]
        problem: CheckpointProblem,
    },
    /// The caller's event hook stopped the run.
    #[error("{0}")]
    Hook(#[source] HookError),
}

/// The error an event hook of [`Trainer::train`] returns.
pub type HookError = Box<dyn std::error::Error + Send + Sync>;

/// What is wrong with a checkpoint file (or with writing it); [`TrainError::Checkpoint`] adds
/// the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointProblem {
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Tensor(#[from] rlshap_nn::TensorError),
    #[error(transparent)]
    Write(#[from] rlshap_nn::WriteError),
    #[error("stored config: {0}")]
    Config(#[source] crate::ConfigError),
    #[error("state: {0}")]
    State(#[source] serde_json::Error),
    /// A value that does not fit the run (format tag, counters, finiteness, replay).
    #[error("{0}")]
    Invalid(String),
}

/// One point of the learning curve (an evaluation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub step: u64,
    pub episodes: u64,
    pub eval_mean_return: f64,
    pub eval_finished_share: f64,
    pub eval_mean_energy_kwh_per_km: f64,
    pub eval_mean_over_limit_share: f64,
    pub eval_mean_abs_jerk: f64,
    pub eval_mean_travel_time_s: f64,
    /// Mean return of the last 10 training episodes (with exploration noise); none before
    /// the first episode ends.
    pub train_return_mean: Option<f64>,
    /// Mean critic loss over the updates since the previous evaluation.
    pub critic_loss: f64,
    /// Mean actor loss (−Q) over the updates since the previous evaluation.
    pub actor_loss: f64,
    pub sigma: f64,
    /// Caller-supplied wall time in seconds (not used by the learning logic).
    pub elapsed_s: f64,
}

/// CSV header of [`curve_csv`].
pub const CURVE_COLUMNS: &str = "step,episodes,eval_mean_return,eval_finished_share,eval_mean_energy_kwh_per_km,eval_mean_over_limit_share,eval_mean_abs_jerk,eval_mean_travel_time_s,train_return_mean,critic_loss,actor_loss,sigma,elapsed_s";

/// The learning curve as CSV.
pub fn curve_csv(points: &[CurvePoint]) -> String {
    let mut s = String::from(CURVE_COLUMNS);
    s.push('\n');
    for p in points {
        s.push_str(&format!(
            "{},{},{:.4},{:.3},{:.5},{:.5},{:.4},{:.2},{},{:.6},{:.5},{:.4},{:.1}\n",
            p.step,
            p.episodes,
            p.eval_mean_return,
            p.eval_finished_share,
            p.eval_mean_energy_kwh_per_km,
            p.eval_mean_over_limit_share,
            p.eval_mean_abs_jerk,
            p.eval_mean_travel_time_s,
            p.train_return_mean
                .map_or(String::new(), |r| format!("{r:.4}")),
            p.critic_loss,
            p.actor_loss,
            p.sigma,
            p.elapsed_s
        ));
    }
    s
}

/// What happened, for progress display.
#[derive(Debug)]
pub enum Event<'a> {
    /// Emitted every 100 steps.
    Progress { step: u64 },
    /// An evaluation finished; `best` if it is the best so far.
    Eval { point: &'a CurvePoint, best: bool },
    /// A checkpoint was written.
    Checkpoint { path: &'a Path, step: u64 },
}

/// The best actor so far and its evaluation.
#[derive(Debug, Clone)]
pub struct Best {
    pub step: u64,
    pub eval_mean_return: f64,
    pub actor: Mlp<f32>,
}

/// A DDPG training run.
#[derive(Debug)]
pub struct Trainer {
    pub cfg: Config,
    pub seed: u64,
    pub agent: Agent,
    pub buffer: ReplayBuffer,
    rng: ChaCha8Rng,
    noise: Noise,
    env: Env,
    obs: Observation,
    obs_norm: [f32; OBS_DIM],
    batch: Batch,
    /// Environment steps taken.
    pub step: u64,
    /// Training episodes completed.
    pub episodes: u64,
    resets: u64,
    episode_actions: Vec<f64>,
    episode_return: f64,
    recent_returns: VecDeque<f64>,
    stat_sums: [f64; 3],
    pub curve: Vec<CurvePoint>,
    pub best: Option<Best>,
    /// Wall time of the run in seconds, maintained by the caller (recorded only).
    pub elapsed_s: f64,
}

fn normalize(obs: &Observation, out: &mut [f32; OBS_DIM]) {
    for (o, f) in out.iter_mut().zip(ACTOR_FEATURES) {
        *o = f.normalize(obs.raw[f.index()]) as f32;
    }
}

/// The deterministic policy of an actor on raw observations.
pub fn actor_policy(actor: &Mlp<f32>) -> impl FnMut(&Observation) -> f64 + '_ {
    let mut ws = rlshap_nn::Workspace::new(actor, 1);
    let mut x = [0.0f32; OBS_DIM];
    move |obs| {
        normalize(obs, &mut x);
        actor.forward_ws(&mut ws, &x, 1)[0] as f64
    }
}

impl Trainer {
    /// A new run.
    pub fn new(cfg: Config, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let agent = Agent::new(OBS_DIM, &cfg.agent, &mut rng);
        Self::with_agent(cfg, seed, agent, rng)
    }

    fn with_agent(cfg: Config, seed: u64, agent: Agent, rng: ChaCha8Rng) -> Self {
        let mut env = Env::random(seed, EnvConfig::default());
        let obs = env.reset();
        let mut obs_norm = [0.0; OBS_DIM];
        normalize(&obs, &mut obs_norm);
        Trainer {
            buffer: ReplayBuffer::new(OBS_DIM, cfg.agent.buffer_size),
            noise: Noise::new(cfg.noise.kind, cfg.noise.theta),
            batch: Batch::new(cfg.agent.batch_size, OBS_DIM),
            cfg,
            seed,
            agent,
            rng,
            env,
            obs,
            obs_norm,
            step: 0,
            episodes: 0,
            resets: 1,
            episode_actions: Vec::with_capacity(2048),
            episode_return: 0.0,
            recent_returns: VecDeque::with_capacity(RECENT),
            stat_sums: [0.0; 3],
            curve: Vec::new(),
            best: None,
            elapsed_s: 0.0,
        }
    }

    /// One environment step, then (after the warm-up) `updates_per_step` gradient updates.
    pub fn step_once(&mut self) -> Result<(), TrainError> {
        let warm = self.step < self.cfg.train.warmup_steps;
        let a = if warm {
            self.rng.random_range(-1.0f64..=1.0)
        } else {
            let mu = self.agent.act(&self.obs_norm) as f64;
            let n = self
                .noise
                .sample(self.cfg.sigma_at(self.step), &mut self.rng);
            (mu + n).clamp(-1.0, 1.0)
        };
        self.episode_actions.push(a);
        let s = self.env.step(a);
        let mut next = [0.0f32; OBS_DIM];
        normalize(&s.obs, &mut next);
        self.buffer.push(
            &self.obs_norm,
            a as f32,
            s.reward as f32,
            &next,
            s.terminated,
        );
        self.step += 1;
        self.episode_return += s.reward;
        if s.terminated || s.truncated {
            self.episodes += 1;
            if self.recent_returns.len() == RECENT {
                self.recent_returns.pop_front();
            }
            self.recent_returns.push_back(self.episode_return);
            self.episode_return = 0.0;
            self.episode_actions.clear();
            self.noise.reset();
            self.obs = self.env.reset();
            self.resets += 1;
        } else {
            self.obs = s.obs;
        }
        normalize(&self.obs, &mut self.obs_norm);

        if self.step >= self.cfg.train.warmup_steps && self.buffer.len() >= self.batch.rows {
            for _ in 0..self.cfg.train.updates_per_step {
                self.buffer.sample(&mut self.rng, &mut self.batch);
                let st: UpdateStats = self.agent.update(&self.batch);
                if !st.critic_loss.is_finite() {
                    return Err(TrainError::NonFinite {
                        step: self.step,
                        what: "critic loss",
                    });
                }
                if !st.actor_loss.is_finite() {
                    return Err(TrainError::NonFinite {
                        step: self.step,
                        what: "actor loss",
                    });
                }
                self.stat_sums[0] += st.critic_loss;
                self.stat_sums[1] += st.actor_loss;
                self.stat_sums[2] += 1.0;
            }
        }
        Ok(())
    }

    /// Evaluates the current actor with the configured protocol.
    pub fn evaluate(&self) -> EvalReport {
        let t = &self.cfg.train;
        evaluate_random(
            t.eval_seed,
            t.eval_episodes,
            &mut actor_policy(&self.agent.actor),
        )
    }

    /// Evaluates now and appends a curve point; returns whether it is the best so far.
    pub fn record_eval(&mut self) -> bool {
        let r = self.evaluate();
        let n = self.stat_sums[2].max(1.0);
        let p = CurvePoint {
            step: self.step,
            episodes: self.episodes,
            eval_mean_return: r.mean_return,
            eval_finished_share: r.finished_share,
            eval_mean_energy_kwh_per_km: r.mean_energy_kwh_per_km,
            eval_mean_over_limit_share: r.mean_over_limit_share,
            eval_mean_abs_jerk: r.mean_abs_jerk,
            eval_mean_travel_time_s: r.mean_travel_time_s,
            train_return_mean: (!self.recent_returns.is_empty()).then(|| {
                self.recent_returns.iter().sum::<f64>() / self.recent_returns.len() as f64
            }),
            critic_loss: self.stat_sums[0] / n,
            actor_loss: self.stat_sums[1] / n,
            sigma: self.cfg.sigma_at(self.step),
            elapsed_s: self.elapsed_s,
        };
        self.stat_sums = [0.0; 3];
        let best = self
            .best
            .as_ref()
            .is_none_or(|b| r.mean_return > b.eval_mean_return);
        if best {
            self.best = Some(Best {
                step: self.step,
                eval_mean_return: r.mean_return,
                actor: self.agent.actor.clone(),
            });
        }
        self.curve.push(p);
        best
    }

    /// Trains until `self.step == until`, evaluating every `eval_every` steps (and at the
    /// end) and writing a checkpoint every `checkpoint_every` steps (and at the end) when
    /// `checkpoint` is given. `on_event` may stop the run by returning an error.
    pub fn train(
        &mut self,
        until: u64,
        checkpoint: Option<&Path>,
        on_event: &mut dyn FnMut(&mut Trainer, Event<'_>) -> Result<(), HookError>,
    ) -> Result<(), TrainError> {
        let (ev, ck) = (self.cfg.train.eval_every, self.cfg.train.checkpoint_every);
        while self.step < until {
            self.step_once()?;
            if self.step % 100 == 0 {
                on_event(self, Event::Progress { step: self.step }).map_err(TrainError::Hook)?;
            }
            let last = self.step == until;
            if (ev > 0 && self.step % ev == 0) || last {
                let best = self.record_eval();
                if let Some(p) = self.curve.last().cloned() {
                    on_event(self, Event::Eval { point: &p, best }).map_err(TrainError::Hook)?;
                }
            }
            if let Some(path) = checkpoint {
                if (ck > 0 && self.step % ck == 0) || last {
                    self.save_checkpoint(path)?;
                    on_event(
                        self,
                        Event::Checkpoint {
                            path,
                            step: self.step,
                        },
                    )
                    .map_err(TrainError::Hook)?;
                }
            }
        }
        Ok(())
    }

    /// The actor chosen by `train.export` (best evaluation or last), its step and return.
    pub fn export_actor(&self) -> (Mlp<f32>, u64, Option<f64>) {
        match (&self.best, self.cfg.train.export) {
            (Some(b), ExportChoice::Best) => (b.actor.clone(), b.step, Some(b.eval_mean_return)),
            _ => {
                let r = self
                    .curve
                    .last()
                    .filter(|p| p.step == self.step)
                    .map(|p| p.eval_mean_return);
                (self.agent.actor.clone(), self.step, r)
            }
        }
    }

    /// The model file content: the exported actor, normalization, a background set of
    /// `train.background_states` states visited by that actor on random tracks, and metadata.
    pub fn export_model(&self, name: &str) -> ActorModel {
        let (actor, actor_step, ret) = self.export_actor();
        let ret = ret.unwrap_or_else(|| {
            let t = &self.cfg.train;
            evaluate_random(t.eval_seed, t.eval_episodes, &mut actor_policy(&actor)).mean_return
        });
        let background = collect_background(
            &actor,
            self.cfg.train.background_seed,
            self.cfg.train.background_states,
        );
        let mut metadata = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            metadata.insert(k.to_string(), v);
        };
        put("name", name.to_string());
        put("format", rlshap_nn::model::FORMAT.to_string());
        put("rlshap_version", env!("CARGO_PKG_VERSION").to_string());
        put("config", self.cfg.to_toml());
        put("seed", self.seed.to_string());
        put("steps", actor_step.to_string());
        put("total_steps", self.step.to_string());
        put("eval_mean_return", format!("{ret}"));
        put(
            "eval_protocol",
            format!(
                "random tracks, env seed {}, {} consecutive episodes, deterministic actor",
                self.cfg.train.eval_seed, self.cfg.train.eval_episodes
            ),
        );
        put(
            "export",
            format!("{:?}", self.cfg.train.export).to_lowercase(),
        );
        put("training_wall_time_s", format!("{:.0}", self.elapsed_s));
        put(
            "feature_units",
            serde_json::to_string(&ACTOR_FEATURES.map(|f| f.unit())).unwrap_or_default(),
        );
        put(
            "input_normalization",
            "x_norm = (x - input_min) / (input_max - input_min)".to_string(),
        );
        put(
            "background",
            format!(
                "{} states visited by this actor on random tracks (env seed {}), raw units",
                background.as_ref().map_or(0, Background::len),
                self.cfg.train.background_seed
            ),
        );
        ActorModel {
            actor,
            feature_names: ACTOR_FEATURES
                .iter()
                .map(|f| f.name().to_string())
                .collect(),
            input_min: ACTOR_FEATURES.iter().map(|f| f.bounds().0).collect(),
            input_max: ACTOR_FEATURES.iter().map(|f| f.bounds().1).collect(),
            background,
            metadata,
            clip_appended: false,
            onnx: None,
        }
    }
}

/// `k` states visited by `actor` on random tracks (seed `seed`), raw units, drawn without
/// replacement from all states of as many episodes as needed (at least `k` states).
pub fn collect_background(actor: &Mlp<f32>, seed: u64, k: usize) -> Option<Background> {
    if k == 0 {
        return None;
    }
    let mut env = Env::random(seed, EnvConfig::default());
    let mut policy = actor_policy(actor);
    let mut states: Vec<[f64; OBS_DIM]> = Vec::new();
    let mut episodes = 0;
    while states.len() < k.max(1000) && episodes < 100 {
        let mut obs = env.reset();
        episodes += 1;
        loop {
            states.push(obs.actor_raw());
            let s = env.step(policy(&obs));
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Partial Fisher–Yates.
    let k = k.min(states.len());
    for i in 0..k {
        let j = rng.random_range(i..states.len());
        states.swap(i, j);
    }
    Some(Background {
        n_features: OBS_DIM,
        states: states[..k].iter().flatten().copied().collect(),
        weights: None,
    })
}
