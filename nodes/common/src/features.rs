//! The actor's input features read from the suite's messages, in the model's own order.

use anyhow::{anyhow, Result};
use rlshap_msgs::{SpeedLimitPreview, VehicleState};
use rlshap_nn::model::ActorModel;
use rlshap_sim::envelope::Envelope;
use rlshap_sim::{AccelTables, Feature};

/// Resolves a model's feature names to simulator features; an unknown name is an error.
pub fn resolve(names: &[String]) -> Result<Vec<Feature>> {
    Ok(rlshap_sim::features_by_name(names)?)
}

/// The raw value of one feature from a state and its preview.
pub fn value(f: Feature, s: &VehicleState, p: &SpeedLimitPreview) -> f64 {
    match f {
        Feature::Velocity => s.velocity,
        Feature::PrevAcceleration => s.prev_acceleration,
        Feature::CurrentSpeedLimit => p.current_limit,
        Feature::FutureSpeedLimit1 => p.future_limit_1,
        Feature::FutureSpeedLimit2 => p.future_limit_2,
        Feature::FutureDistance1 => p.future_distance_1,
        Feature::FutureDistance2 => p.future_distance_2,
        Feature::EnergyFactor => s.energy_factor,
    }
}

/// All raw values in order, finite or not (for the plausibility gate, which names the bad one).
pub fn raw_values(features: &[Feature], s: &VehicleState, p: &SpeedLimitPreview) -> Vec<f64> {
    features.iter().map(|&f| value(f, s, p)).collect()
}

/// The plausibility envelope of a model's inputs: the BMW i3's physics and the model's
/// training bounds (its metadata) widened by the stated margin.
pub fn envelope(features: &[Feature], model: &ActorModel) -> Result<Envelope> {
    Envelope::new(
        features,
        &model.input_min,
        &model.input_max,
        &AccelTables::bmw_i3(),
    )
    .map_err(|e| anyhow!("the model's input bounds: {e}"))
}
