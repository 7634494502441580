//! The LongiControl environment: a single-lane electric vehicle (BMW i3 2014) that must follow
//! changing speed limits over a 1 km route, with a 150 m preview of the next two limits.
//!
//! This crate is a bit-compatible port of the original Python environment
//! (`gym_longicontrol`, Gym 0.21 API) and follows `docs/longicontrol-spec.md` (copied from the project brief) step by step:
//! the same physics, power model, reward terms, observation and, for random tracks, the same
//! random-number stream (our seed `N` draws the original's tracks for seed `N`).
//! It has no ROS types, no wall clock and no global random state.
//!
//! ```
//! use rlshap_sim::{Env, EnvConfig, Track};
//! let mut env = Env::fixed(Track::preset("paper").unwrap(), EnvConfig::default());
//! let obs = env.reset();
//! assert_eq!(obs.raw[0], 0.0); // standing still at the start
//! let step = env.step(1.0);
//! assert!(step.info.velocity > 0.0 && !step.terminated);
//! ```

mod accel;
mod actions;
mod env;
pub mod envelope;
mod error;
mod features;
mod fmt;
mod power;
mod rng;
mod rollout;
pub mod track;

pub use accel::AccelTables;
pub use actions::parse_actions;
pub use env::{Env, EnvConfig, RewardTerms, Step, StepInfo, VehicleState};
pub use envelope::{Envelope, Verdict};
pub use error::{ActionsError, PowerModelError, TrackError, TrackFileError, TrackSourceError};
pub use features::{
    features_by_name, Feature, Observation, UnknownFeature, ACTOR_FEATURES, ALL_FEATURES,
};
pub use fmt::py_repr;
pub use power::PowerModel;
pub use rng::{gym_seed_key, Mt19937, TrackRng};
pub use rollout::{rollout, Rollout, CSV_COLUMNS};
pub use track::{Preset, Sensor, SensorReading, Track, TrackSource};

/// Control period in seconds (10 Hz).
pub const DT: f64 = 0.1;
/// Length of every route in metres; an episode terminates at `x >= TRACK_LENGTH`.
pub const TRACK_LENGTH: f64 = 1000.0;
/// Preview range of the speed-limit sensor in metres.
pub const SENSOR_RANGE: f64 = 150.0;
/// Steps after which an episode is truncated (180 s at 10 Hz).
pub const MAX_EPISODE_STEPS: u32 = 1800;

/// Vehicle parameters of the BMW i3 2014 model used by the original environment.
pub mod vehicle {
    /// Gravitational acceleration (m/s²).
    pub const G: f64 = 9.81;
    /// Rolling-friction coefficient.
    pub const ROLLING_FRICTION: f64 = 0.015;
    /// Air density (kg/m³).
    pub const AIR_DENSITY: f64 = 1.2;
    /// Vehicle mass (kg).
    pub const MASS: f64 = 1443.0;
    /// Frontal area (m²).
    pub const FRONTAL_AREA: f64 = 2.38;
    /// Drag coefficient.
    pub const DRAG_COEFF: f64 = 0.29;
    /// Acceleration limits (m/s²).
    pub const ACCEL_LIMITS: [f64; 2] = [-3.0, 3.0];
    /// Velocity limits (m/s).
    pub const VELOCITY_LIMITS: [f64; 2] = [0.0, 37.0];
    /// Electric power limits (kW).
    pub const POWER_LIMITS: [f64; 2] = [-50.0, 75.0];
}
