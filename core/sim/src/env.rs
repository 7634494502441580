//! The LongiControl environment: [`Env`] with reset/step, vehicle state, reward terms and
//! termination, as the original Python environment computes them.

use crate::accel::AccelTables;
use crate::features::Observation;
use crate::power::PowerModel;
use crate::rng::TrackRng;
use crate::track::{Sensor, SensorReading, Track};
use crate::{vehicle, DT, MAX_EPISODE_STEPS, TRACK_LENGTH};

/// Configuration of an environment (the original's constructor arguments).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvConfig {
    /// Weights of the reward terms (forward, energy, jerk, safe); default `[1, 0.5, 1, 1]`.
    pub reward_weights: [f64; 4],
    /// The constant 8th observation feature; it never scales the reward (quirk of the original).
    pub energy_factor: f64,
    /// Steps after which an episode is truncated (default 1800).
    pub max_episode_steps: u32,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            reward_weights: [1.0, 0.5, 1.0, 1.0],
            energy_factor: 1.0,
            max_episode_steps: MAX_EPISODE_STEPS,
        }
    }
}

/// The vehicle's state between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Position along the route (m).
    pub position: f64,
    /// Speed (m/s).
    pub velocity: f64,
    /// Acceleration applied in the last step (m/s²).
    pub acceleration: f64,
    /// Same as `acceleration` after a step (the original's `prev_acceleration`).
    pub prev_acceleration: f64,
    /// |Δacceleration| / dt of the last step (m/s³).
    pub jerk: f64,
    /// Episode time (s), accumulated by repeated `+= dt` as the original.
    pub time: f64,
    /// Energy drawn since reset (kWh).
    pub energy_kwh: f64,
    /// Steps taken since reset.
    pub steps: u32,
}

/// The four reward terms, already negated (penalties are ≤ 0, recuperation can make the energy
/// term positive), as in the reference CSVs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    pub forward: f64,
    pub energy: f64,
    pub jerk: f64,
    pub safe: f64,
}

impl RewardTerms {
    /// The weighted sum with weights (forward, energy, jerk, safe).
    #[inline]
    pub fn weighted(&self, w: &[f64; 4]) -> f64 {
        self.forward * w[0] + self.energy * w[1] + self.jerk * w[2] + self.safe * w[3]
    }
}

/// Everything a step computed (the reference CSV's columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// The action as passed in.
    pub action_raw: f64,
    /// The action clipped to [−1, 1] (non-finite actions coast: 0).
    pub action: f64,
    /// Speed and previous acceleration before the step.
    pub v_before: f64,
    pub a_prev_before: f64,
    /// Table accelerations at `v_before` (m/s²).
    pub a_min: f64,
    pub a_zero: f64,
    pub a_max: f64,
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
    pub jerk: f64,
    pub time: f64,
    pub sensor: SensorReading,
    /// Power at (new velocity, acceleration), kW.
    pub power_kw: f64,
    pub energy_step_kwh: f64,
    pub energy_total_kwh: f64,
    /// Step count after this step (1 for the first).
    pub step: u32,
}

/// The result of [`Env::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub obs: Observation,
    pub reward: f64,
    pub terms: RewardTerms,
    /// The route's end was reached (`x ≥ 1000 m`).
    pub terminated: bool,
    /// The step limit was reached without terminating.
    pub truncated: bool,
    pub info: StepInfo,
}

/// The LongiControl environment.
#[derive(Debug, Clone)]
pub struct Env {
    cfg: EnvConfig,
    tables: AccelTables,
    power: PowerModel,
    track: Track,
    rng: Option<TrackRng>,
    st: VehicleState,
    sensor: SensorReading,
}

impl Env {
    /// An environment on a fixed track (the original's `DeterministicTrack`).
    pub fn fixed(track: Track, cfg: EnvConfig) -> Self {
        let sensor = track.sense(0.0);
        Env {
            cfg,
            tables: AccelTables::bmw_i3(),
            power: PowerModel::bmw_i3(),
            track,
            rng: None,
            st: VehicleState::default(),
            sensor,
        }
    }

    /// An environment that draws a new random track at every reset (the original's
    /// `StochasticTrack` after `seed(seed)`); the same seed gives the original's tracks.
    pub fn random(seed: u64, cfg: EnvConfig) -> Self {
        // Placeholder until the first reset draws a track.
        let mut env = Self::fixed(Track::from_drawn(vec![0.0], &[50]), cfg);
        env.rng = Some(TrackRng::from_seed(seed));
        env
    }

    /// Reseeds the track generator (the original's `env.seed(seed)`); a fixed-track environment
    /// becomes a random-track one.
    pub fn seed(&mut self, seed: u64) {
        self.rng = Some(TrackRng::from_seed(seed));
    }

    /// Starts a new episode; a random-track environment first draws a new track.
    pub fn reset(&mut self) -> Observation {
        if let Some(rng) = self.rng.as_mut() {
            let (pos, lim) = rng.draw();
            self.track = Track::from_drawn(pos, &lim);
        }
        self.restart()
    }

    /// Starts a new episode on the given track (kept for later resets of a fixed environment).
    pub fn reset_with_track(&mut self, track: Track) -> Observation {
        self.track = track;
        self.rng = None;
        self.restart()
    }

    fn restart(&mut self) -> Observation {
        self.st = VehicleState::default();
        self.sensor = self.track.sense(0.0);
        self.observation()
    }

    /// The current track.
    pub fn track(&self) -> &Track {
        &self.track
    }

    /// The vehicle state.
    pub fn state(&self) -> &VehicleState {
        &self.st
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The current sensor reading.
    pub fn sensor(&self) -> &SensorReading {
        &self.sensor
    }

    /// The current observation.
    pub fn observation(&self) -> Observation {
        let s = &self.sensor;
        Observation {
            raw: [
                self.st.velocity,
                self.st.prev_acceleration,
                s.current_limit,
                s.future_limits[0],
                s.future_limits[1],
                s.future_distances[0],
                s.future_distances[1],
                self.cfg.energy_factor,
            ],
        }
    }

    /// Advances one 0.1 s step with the normalized action (clipped to [−1, 1]; 0 coasts).
    pub fn step(&mut self, action: f64) -> Step {
        let u = if action.is_finite() {
            action.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let st = &mut self.st;
        let v_before = st.velocity;
        let a_prev_before = st.prev_acceleration;
        let range = self.tables.lookup(v_before);
        let acc = AccelTables::map(range, u);

        st.position += 0.5 * acc * (DT * DT) + v_before * DT;
        st.velocity += acc * DT;
        st.acceleration = acc;
        self.sensor = self.track.sense(st.position);
        st.time += DT;
        st.jerk = (acc - st.prev_acceleration).abs() / DT;
        st.prev_acceleration = acc;
        st.steps += 1;
        let terminated = st.position >= TRACK_LENGTH;
        let truncated = !terminated && st.steps >= self.cfg.max_episode_steps;

        // Reward (docs/longicontrol-spec.md §7), operation order as the original.
        let v_lim = self.sensor.current_limit;
        let forward = (st.velocity - v_lim).abs() / v_lim;
        let power_kw = self.power.power_kw(st.velocity, acc);
        let energy_step_kwh = power_kw * DT / 3600.0;
        let energy = energy_step_kwh / (vehicle::POWER_LIMITS[1] * DT / 3600.0);
        st.energy_kwh += energy_step_kwh;
        let jerk = st.jerk / ((vehicle::ACCEL_LIMITS[1] - vehicle::ACCEL_LIMITS[0]) / DT);
        let safe = if st.velocity > v_lim { 1.0 } else { 0.0 };
        let terms = RewardTerms {
            forward: -forward,
            energy: -energy,
            jerk: -jerk,
            safe: -safe,
        };
        let reward = terms.weighted(&self.cfg.reward_weights);

        let info = StepInfo {
            action_raw: action,
            action: u,
            v_before,
            a_prev_before,
            a_min: range.min,
            a_zero: range.zero,
            a_max: range.max,
            position: st.position,
            velocity: st.velocity,
            acceleration: acc,
            jerk: st.jerk,
            time: st.time,
            sensor: self.sensor,
            power_kw,
            energy_step_kwh,
            energy_total_kwh: st.energy_kwh,
            step: st.steps,
        };
        Step {
            obs: self.observation(),
            reward,
            terms,
            terminated,
            truncated,
            info,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_observation_matches_spec() {
        let mut env = Env::fixed(Track::preset("original").unwrap(), EnvConfig::default());
        let n = env.reset().normalized();
        assert_eq!(n[1], 0.5);
        assert_eq!(n[7], 0.2);
        assert_eq!(n[0], 0.0);
    }

    #[test]
    fn coasting_from_standstill_stays_put_and_nan_coasts() {
        let mut env = Env::fixed(Track::preset("paper").unwrap(), EnvConfig::default());
        env.reset();
        let s = env.step(f64::NAN);
        assert_eq!(s.info.action, 0.0);
        assert_eq!(s.info.velocity, 0.0);
        assert!(s.reward.is_finite());
    }

    #[test]
    fn truncates_at_the_step_limit() {
        let cfg = EnvConfig {
            max_episode_steps: 5,
            ..EnvConfig::default()
        };
        let mut env = Env::fixed(Track::preset("paper").unwrap(), cfg);
        env.reset();
        let flags: Vec<(bool, bool)> = (0..5)
            .map(|_| {
                let s = env.step(0.0);
                (s.terminated, s.truncated)
            })
            .collect();
        assert_eq!(flags[3], (false, false));
        assert_eq!(flags[4], (false, true));
    }

    #[test]
    fn same_seed_same_tracks_and_reseed_restarts_stream() {
        let mut a = Env::random(7, EnvConfig::default());
        let mut b = Env::random(7, EnvConfig::default());
        for _ in 0..5 {
            a.reset();
            b.reset();
            assert_eq!(a.track(), b.track());
        }
        a.seed(7);
        a.reset();
        let mut c = Env::random(7, EnvConfig::default());
        c.reset();
        assert_eq!(a.track(), c.track());
    }
}
