//! Rollouts: a recorded episode and its reference-format CSV.

use crate::env::{Env, Step, VehicleState};
use crate::features::Observation;
use crate::fmt::py_repr;
use crate::track::{SensorReading, Track};
use std::io::{self, Write};

/// Column names of a rollout CSV, identical to the reference trajectories'.
pub const CSV_COLUMNS: [&str; 44] = [
    "step",
    "time",
    "action_raw",
    "action",
    "v_before",
    "a_prev_before",
    "a_min",
    "a_zero",
    "a_max",
    "position",
    "velocity",
    "acceleration",
    "jerk",
    "current_limit",
    "future_limit_1",
    "future_limit_2",
    "future_distance_1",
    "future_distance_2",
    "power_kW",
    "energy_step_kWh",
    "energy_total_kWh",
    "r_forward",
    "r_energy",
    "r_jerk",
    "r_safe",
    "reward",
    "done",
    "truncated",
    "obs_raw_velocity",
    "obs_raw_prev_acceleration",
    "obs_raw_current_limit",
    "obs_raw_future_limit_1",
    "obs_raw_future_limit_2",
    "obs_raw_future_distance_1",
    "obs_raw_future_distance_2",
    "obs_raw_energy_factor",
    "obs_velocity",
    "obs_prev_acceleration",
    "obs_current_limit",
    "obs_future_limit_1",
    "obs_future_limit_2",
    "obs_future_distance_1",
    "obs_future_distance_2",
    "obs_energy_factor",
];

/// A recorded episode: the state after reset and every step.
#[derive(Debug, Clone)]
pub struct Rollout {
    pub track: Track,
    pub initial_state: VehicleState,
    pub initial_sensor: SensorReading,
    pub initial_obs: Observation,
    pub steps: Vec<Step>,
}

/// Resets `env` and applies `actions` in order until the episode ends (terminated or truncated)
/// or the actions run out.
pub fn rollout(env: &mut Env, actions: impl IntoIterator<Item = f64>) -> Rollout {
    let initial_obs = env.reset();
    let mut r = Rollout {
        track: env.track().clone(),
        initial_state: *env.state(),
        initial_sensor: *env.sensor(),
        initial_obs,
        steps: Vec::new(),
    };
    for a in actions {
        let s = env.step(a);
        r.steps.push(s);
        if s.terminated || s.truncated {
            break;
        }
    }
    r
}

impl Rollout {
    /// Whether the last step ended the episode.
    pub fn finished(&self) -> bool {
        self.steps
            .last()
            .is_some_and(|s| s.terminated || s.truncated)
    }

    /// Sum of rewards.
    pub fn total_return(&self) -> f64 {
        self.steps.iter().map(|s| s.reward).sum()
    }

    /// Writes the CSV with the reference columns (floats in Python's shortest round-trip form).
    pub fn write_csv<W: Write>(&self, mut w: W) -> io::Result<()> {
        writeln!(w, "{}", CSV_COLUMNS.join(","))?;
        let mut row: Vec<String> = Vec::with_capacity(CSV_COLUMNS.len());
        let f = py_repr;

        let st = &self.initial_state;
        let s = &self.initial_sensor;
        row.extend(["0".to_string(), f(st.time)]);
        row.extend(std::iter::repeat_n(String::new(), 7));
        row.extend([
            f(st.position),
            f(st.velocity),
            f(st.acceleration),
            String::new(),
        ]);
        push_sensor(&mut row, s);
        row.extend([String::new(), String::new(), f(st.energy_kwh)]);
        row.extend(std::iter::repeat_n(String::new(), 5));
        row.extend(["0".to_string(), "0".to_string()]);
        push_obs(&mut row, &self.initial_obs);
        writeln!(w, "{}", row.join(","))?;

        for step in &self.steps {
            row.clear();
            let i = &step.info;
            row.extend([
                i.step.to_string(),
                f(i.time),
                f(i.action_raw),
                f(i.action),
                f(i.v_before),
                f(i.a_prev_before),
                f(i.a_min),
                f(i.a_zero),
                f(i.a_max),
                f(i.position),
                f(i.velocity),
                f(i.acceleration),
                f(i.jerk),
            ]);
            push_sensor(&mut row, &i.sensor);
            let t = &step.terms;
            row.extend([
                f(i.power_kw),
                f(i.energy_step_kwh),
                f(i.energy_total_kwh),
                f(t.forward),
                f(t.energy),
                f(t.jerk),
                format!("{}", t.safe as i64),
                f(step.reward),
                u8::from(step.terminated || step.truncated).to_string(),
                u8::from(step.truncated).to_string(),
            ]);
            push_obs(&mut row, &step.obs);
            writeln!(w, "{}", row.join(","))?;
        }
        Ok(())
    }
}

fn push_sensor(row: &mut Vec<String>, s: &SensorReading) {
    row.extend(
        [
            s.current_limit,
            s.future_limits[0],
            s.future_limits[1],
            s.future_distances[0],
            s.future_distances[1],
        ]
        .map(py_repr),
    );
}

fn push_obs(row: &mut Vec<String>, obs: &Observation) {
    row.extend(obs.raw.iter().map(|&x| py_repr(x)));
    row.extend(obs.normalized().iter().map(|&x| py_repr(x)));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::ALL_FEATURES;

    #[test]
    fn columns_match_feature_names() {
        let cols = CSV_COLUMNS;
        for f in ALL_FEATURES {
            assert!(cols.contains(&format!("obs_raw_{}", f.csv_name()).as_str()));
            assert!(cols.contains(&format!("obs_{}", f.csv_name()).as_str()));
        }
    }
}
