//! The observation's features: names, bounds, units, labels and order.

/// A state feature of the LongiControl observation, in the original's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Feature {
    Velocity,
    PrevAcceleration,
    CurrentSpeedLimit,
    FutureSpeedLimit1,
    FutureSpeedLimit2,
    FutureDistance1,
    FutureDistance2,
    EnergyFactor,
}

/// All eight features of the original observation, in order.
pub const ALL_FEATURES: [Feature; 8] = [
    Feature::Velocity,
    Feature::PrevAcceleration,
    Feature::CurrentSpeedLimit,
    Feature::FutureSpeedLimit1,
    Feature::FutureSpeedLimit2,
    Feature::FutureDistance1,
    Feature::FutureDistance2,
    Feature::EnergyFactor,
];

/// The paper's seven actor inputs, in order (the constant `energy_factor` left out).
pub const ACTOR_FEATURES: [Feature; 7] = [
    Feature::Velocity,
    Feature::PrevAcceleration,
    Feature::CurrentSpeedLimit,
    Feature::FutureSpeedLimit1,
    Feature::FutureSpeedLimit2,
    Feature::FutureDistance1,
    Feature::FutureDistance2,
];

impl Feature {
    /// Position in the 8-feature observation.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The name used throughout the project (model metadata, CSV, messages): the paper's.
    pub const fn name(self) -> &'static str {
        match self {
            Feature::Velocity => "velocity",
            Feature::PrevAcceleration => "prev_acceleration",
            Feature::CurrentSpeedLimit => "current_speed_limit",
            Feature::FutureSpeedLimit1 => "future_speed_limit_1",
            Feature::FutureSpeedLimit2 => "future_speed_limit_2",
            Feature::FutureDistance1 => "future_distance_1",
            Feature::FutureDistance2 => "future_distance_2",
            Feature::EnergyFactor => "energy_factor",
        }
    }

    /// The column suffix of the reference trajectories (`obs_raw_<suffix>`, `obs_<suffix>`).
    pub const fn csv_name(self) -> &'static str {
        match self {
            Feature::CurrentSpeedLimit => "current_limit",
            Feature::FutureSpeedLimit1 => "future_limit_1",
            Feature::FutureSpeedLimit2 => "future_limit_2",
            other => other.name(),
        }
    }

    /// Human-readable label (the paper's Table 1 wording) for plots and tables.
    pub const fn label(self) -> &'static str {
        match self {
            Feature::Velocity => "Velocity",
            Feature::PrevAcceleration => "Previous acceleration",
            Feature::CurrentSpeedLimit => "Current speed limit",
            Feature::FutureSpeedLimit1 => "Future speed limit 1",
            Feature::FutureSpeedLimit2 => "Future speed limit 2",
            Feature::FutureDistance1 => "Distance to future speed limit 1",
            Feature::FutureDistance2 => "Distance to future speed limit 2",
            Feature::EnergyFactor => "Energy factor",
        }
    }

    /// Physical unit of the raw value.
    pub const fn unit(self) -> &'static str {
        match self {
            Feature::Velocity
            | Feature::CurrentSpeedLimit
            | Feature::FutureSpeedLimit1
            | Feature::FutureSpeedLimit2 => "m/s",
            Feature::PrevAcceleration => "m/s²",
            Feature::FutureDistance1 | Feature::FutureDistance2 => "m",
            Feature::EnergyFactor => "-",
        }
    }

    /// Min-max normalization bounds `(min, max)` of the original environment.
    pub const fn bounds(self) -> (f64, f64) {
        match self {
            Feature::Velocity
            | Feature::CurrentSpeedLimit
            | Feature::FutureSpeedLimit1
            | Feature::FutureSpeedLimit2 => (0.0, 37.0),
            Feature::PrevAcceleration => (-3.0, 3.0),
            Feature::FutureDistance1 | Feature::FutureDistance2 => (0.0, 150.0),
            Feature::EnergyFactor => (0.0, 5.0),
        }
    }

    /// Looks a feature up by its name or its reference-CSV name.
    pub fn from_name(name: &str) -> Option<Feature> {
        ALL_FEATURES
            .into_iter()
            .find(|f| f.name() == name || f.csv_name() == name)
    }

    /// `(raw − min) / (max − min)`, not clipped (as the original).
    #[inline]
    pub fn normalize(self, raw: f64) -> f64 {
        let (lo, hi) = self.bounds();
        (raw - lo) / (hi - lo)
    }

    /// Inverse of [`Feature::normalize`].
    #[inline]
    pub fn denormalize(self, x: f64) -> f64 {
        let (lo, hi) = self.bounds();
        x * (hi - lo) + lo
    }
}

impl std::fmt::Display for Feature {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An observation: the eight raw feature values (physical units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub raw: [f64; 8],
}

impl Observation {
    /// Raw value of one feature.
    #[inline]
    pub fn get(&self, f: Feature) -> f64 {
        self.raw[f.index()]
    }

    /// The original's normalized observation (all eight features).
    pub fn normalized(&self) -> [f64; 8] {
        let mut out = [0.0; 8];
        for (o, f) in out.iter_mut().zip(ALL_FEATURES) {
            *o = f.normalize(self.raw[f.index()]);
        }
        out
    }

    /// Raw values of the chosen features, in the given order.
    pub fn select_raw(&self, features: &[Feature], out: &mut [f64]) {
        for (o, f) in out.iter_mut().zip(features) {
            *o = self.raw[f.index()];
        }
    }

    /// The paper's seven raw actor features.
    pub fn actor_raw(&self) -> [f64; 7] {
        let mut out = [0.0; 7];
        self.select_raw(&ACTOR_FEATURES, &mut out);
        out
    }
}

/// A feature name the simulator does not provide.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the model asks for feature '{0}', which the simulator does not provide")]
pub struct UnknownFeature(pub String);

/// A feature by its name or its reference-CSV name ([`Feature::from_name`]).
impl std::str::FromStr for Feature {
    type Err = UnknownFeature;

    fn from_str(name: &str) -> Result<Feature, UnknownFeature> {
        Feature::from_name(name).ok_or_else(|| UnknownFeature(name.to_string()))
    }
}

/// Maps feature names (as a model file stores them) to features, in order; the first name the
/// simulator does not provide is the error.
pub fn features_by_name<S: AsRef<str>>(names: &[S]) -> Result<Vec<Feature>, UnknownFeature> {
    names.iter().map(|n| n.as_ref().parse()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_order() {
        for (i, f) in ALL_FEATURES.into_iter().enumerate() {
            assert_eq!(f.index(), i);
            assert_eq!(Feature::from_name(f.name()), Some(f));
            assert_eq!(Feature::from_name(f.csv_name()), Some(f));
            assert!((f.denormalize(f.normalize(1.25)) - 1.25).abs() < 1e-12);
        }
        assert_eq!(ACTOR_FEATURES.map(|f| f.name())[6], "future_distance_2");
        assert_eq!(Feature::from_name("nope"), None);
    }
}
