//! Evaluation: the original project's protocol (environment seeded with 2, 10 consecutive
//! random-track episodes, deterministic actor) or one episode on a fixed track, with driving
//! metrics per episode and their means.

use rlshap_sim::{Env, EnvConfig, Observation, Track};
use serde::Serialize;

/// Metrics of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// Sum of rewards.
    pub ret: f64,
    pub steps: u32,
    /// Reached the end of the route (`x ≥ 1000 m`) before the step limit.
    pub finished: bool,
    /// Distance driven in metres.
    pub distance_m: f64,
    /// Travel time in seconds.
    pub travel_time_s: f64,
    /// Battery energy in kWh (negative = net recuperation).
    pub energy_kwh: f64,
    /// Energy per distance, kWh/km.
    pub energy_kwh_per_km: f64,
    /// Share of steps with the speed above the current limit (0..1).
    pub over_limit_share: f64,
    /// Mean |jerk| in m/s³.
    pub mean_abs_jerk: f64,
}

/// Means over the episodes of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    pub episodes: Vec<EpisodeMetrics>,
    pub mean_return: f64,
    pub mean_steps: f64,
    pub finished_share: f64,
    pub mean_travel_time_s: f64,
    pub mean_energy_kwh: f64,
    pub mean_energy_kwh_per_km: f64,
    pub mean_over_limit_share: f64,
    pub mean_abs_jerk: f64,
}

impl EvalReport {
    pub fn from_episodes(episodes: Vec<EpisodeMetrics>) -> Self {
        let n = episodes.len().max(1) as f64;
        let mean = |f: &dyn Fn(&EpisodeMetrics) -> f64| episodes.iter().map(f).sum::<f64>() / n;
        EvalReport {
            mean_return: mean(&|e| e.ret),
            mean_steps: mean(&|e| e.steps as f64),
            finished_share: mean(&|e| if e.finished { 1.0 } else { 0.0 }),
            mean_travel_time_s: mean(&|e| e.travel_time_s),
            mean_energy_kwh: mean(&|e| e.energy_kwh),
            mean_energy_kwh_per_km: mean(&|e| e.energy_kwh_per_km),
            mean_over_limit_share: mean(&|e| e.over_limit_share),
            mean_abs_jerk: mean(&|e| e.mean_abs_jerk),
            episodes,
        }
    }
}

/// Runs one episode from `env.reset()` with a deterministic policy.
pub fn run_episode(env: &mut Env, policy: &mut dyn FnMut(&Observation) -> f64) -> EpisodeMetrics {
    let mut obs = env.reset();
    let mut ret = 0.0;
    let mut over = 0u32;
    let mut jerk = 0.0;
    let mut steps = 0u32;
    loop {
        let a = policy(&obs);
        let s = env.step(a);
        ret += s.reward;
        steps += 1;
        jerk += s.info.jerk.abs();
        if s.info.velocity > s.info.sensor.current_limit {
            over += 1;
        }
        obs = s.obs;
        if s.terminated || s.truncated {
            let st = env.state();
            let km = st.position / 1000.0;
            return EpisodeMetrics {
                ret,
                steps,
                finished: s.terminated,
                distance_m: st.position,
                travel_time_s: st.time,
                energy_kwh: st.energy_kwh,
                energy_kwh_per_km: if km > 0.0 { st.energy_kwh / km } else { 0.0 },
                over_limit_share: over as f64 / steps as f64,
                mean_abs_jerk: jerk / steps as f64,
            };
        }
    }
}

/// The original protocol: a random-track environment seeded with `seed`, `episodes`
/// consecutive episodes.
pub fn evaluate_random(
    seed: u64,
    episodes: u32,
    policy: &mut dyn FnMut(&Observation) -> f64,
) -> EvalReport {
    let mut env = Env::random(seed, EnvConfig::default());
    let eps = (0..episodes)
        .map(|_| run_episode(&mut env, policy))
        .collect();
    EvalReport::from_episodes(eps)
}

/// One episode on a fixed track.
pub fn evaluate_track(track: Track, policy: &mut dyn FnMut(&Observation) -> f64) -> EvalReport {
    let mut env = Env::fixed(track, EnvConfig::default());
    EvalReport::from_episodes(vec![run_episode(&mut env, policy)])
}

/// Maps feature names (as stored in a model file) to observation features.
pub use rlshap_sim::features_by_name;
