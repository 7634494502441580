//! The simulator side of the suite without DDS: episodes, sim time and the messages of a step.

use rlshap_msgs::{Clock, Header, SpeedLimitPreview, Time, VehicleState};
use rlshap_node::StepKey;
use rlshap_sim::{Env, Step, SENSOR_RANGE};

/// Simulation period.
pub const PERIOD_NS: u64 = 100_000_000;

/// The messages published for one state.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    pub state: VehicleState,
    pub preview: SpeedLimitPreview,
    pub clock: Clock,
}

/// Episodes of the environment with a monotonic simulation clock: every step and every reset
/// advances it by 0.1 s, so stamps are unique across episodes.
pub struct SimCore {
    env: Env,
    episodes: u32,
    episode: u32,
    ticks: u64,
    last: Option<Step>,
    returns: Vec<f64>,
    ret: f64,
}

impl SimCore {
    /// `episodes` ≥ 1 episodes; the first starts immediately.
    pub fn new(env: Env, episodes: u32) -> SimCore {
        let mut core = SimCore {
            env,
            episodes: episodes.max(1),
            episode: 0,
            ticks: 0,
            last: None,
            returns: Vec::new(),
            ret: 0.0,
        };
        core.env.reset();
        core
    }

    /// The step whose command is awaited.
    pub fn key(&self) -> StepKey {
        StepKey {
            episode: self.episode,
            step: self.env.state().steps,
        }
    }

    /// Whether the current episode has ended (the last published state is terminal).
    pub fn episode_over(&self) -> bool {
        self.last.is_some_and(|s| s.terminated || s.truncated)
    }

    /// Whether every episode has been driven.
    pub fn finished(&self) -> bool {
        self.episode_over() && self.episode + 1 >= self.episodes
    }

    /// Returns of the finished episodes.
    pub fn returns(&self) -> &[f64] {
        &self.returns
    }

    pub fn episode(&self) -> u32 {
        self.episode
    }

    pub fn env(&self) -> &Env {
        &self.env
    }

    /// Applies the command for the current step and returns the new state's messages.
    pub fn apply(&mut self, action: f64) -> Outputs {
        let s = self.env.step(action);
        self.ticks += 1;
        self.ret += s.reward;
        self.last = Some(s);
        if s.terminated || s.truncated {
            self.returns.push(self.ret);
        }
        self.outputs()
    }

    /// Starts the next episode (after the current one ended).
    pub fn next_episode(&mut self) -> Outputs {
        self.episode += 1;
        self.ticks += 1;
        self.ret = 0.0;
        self.last = None;
        self.env.reset();
        self.outputs()
    }

    /// Simulation time of the current state.
    pub fn stamp(&self) -> Time {
        Time::from_nanos(self.ticks * PERIOD_NS)
    }

    /// The messages of the current state.
    pub fn outputs(&self) -> Outputs {
        let st = self.env.state();
        let sensor = self.env.sensor();
        let header = Header {
            stamp: self.stamp(),
            frame_id: "route".into(),
        };
        let (reward, terms) = self
            .last
            .map_or((0.0, Default::default()), |s| (s.reward, s.terms));
        let power = self.last.map_or(0.0, |s| s.info.power_kw);
        let state = VehicleState {
            header: header.clone(),
            episode: self.episode,
            step: st.steps,
            position: st.position,
            velocity: st.velocity,
            acceleration: st.acceleration,
            prev_acceleration: st.prev_acceleration,
            jerk: st.jerk,
            power,
            energy: st.energy_kwh,
            reward,
            reward_forward: terms.forward,
            reward_energy: terms.energy,
            reward_jerk: terms.jerk,
            reward_safe: terms.safe,
            energy_factor: self.env.config().energy_factor,
            speeding: st.velocity > sensor.current_limit,
            terminated: self.last.is_some_and(|s| s.terminated),
            truncated: self.last.is_some_and(|s| s.truncated),
        };
        let preview = SpeedLimitPreview {
            header,
            episode: self.episode,
            step: st.steps,
            current_limit: sensor.current_limit,
            future_limit_1: sensor.future_limits[0],
            future_limit_2: sensor.future_limits[1],
            future_distance_1: sensor.future_distances[0],
            future_distance_2: sensor.future_distances[1],
            horizon: SENSOR_RANGE,
        };
        Outputs {
            state,
            preview,
            clock: Clock {
                clock: self.stamp(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlshap_sim::{EnvConfig, Track};

    #[test]
    fn episodes_steps_and_monotonic_stamps() {
        let cfg = EnvConfig {
            max_episode_steps: 3,
            ..EnvConfig::default()
        };
        let mut core = SimCore::new(Env::fixed(Track::preset("paper").unwrap(), cfg), 2);
        let o = core.outputs();
        assert_eq!(
            (o.state.episode, o.state.step, o.clock.clock.to_nanos()),
            (0, 0, 0)
        );
        assert_eq!(
            o.preview.current_limit,
            Track::preset("paper").unwrap().limits()[0]
        );
        let mut stamps = vec![o.clock.clock];
        for _ in 0..3 {
            stamps.push(core.apply(1.0).clock.clock);
        }
        assert!(core.episode_over() && !core.finished());
        let last = core.outputs();
        assert!(last.state.truncated && !last.state.terminated);
        assert!(last.state.velocity > 0.0 && last.state.reward < 0.0);
        let o = core.next_episode();
        assert_eq!((o.state.episode, o.state.step), (1, 0));
        stamps.push(o.clock.clock);
        assert!(stamps.windows(2).all(|w| w[0] < w[1]));
        for _ in 0..3 {
            core.apply(0.0);
        }
        assert!(core.finished());
        assert_eq!(core.returns().len(), 2);
    }
}
