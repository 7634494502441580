//! The explainer without DDS: joins state, preview and command of a step, explains the
//! actor's action at that state, and builds the message.

use rlshap_msgs::{
    AccelerationCommand, Explanation as ExplanationMsg, SpeedLimitPreview, VehicleState,
};
use rlshap_nn::model::ActorModel;
use rlshap_node::{features, Joiner, StepKey};
use rlshap_shap::Explainer;
use rlshap_sim::Feature;
use std::time::Instant;

#[derive(Default)]
struct Parts {
    state: Option<VehicleState>,
    preview: Option<SpeedLimitPreview>,
    command: Option<AccelerationCommand>,
}

pub enum Input {
    State(VehicleState),
    Preview(SpeedLimitPreview),
    Command(AccelerationCommand),
}

/// A step ready to be explained.
#[derive(Debug, Clone)]
pub struct Job {
    pub state: VehicleState,
    pub command: AccelerationCommand,
    /// Raw feature values in the model's order.
    pub raw: Vec<f64>,
    pub ready_at: Instant,
}

pub struct Joined {
    features: Vec<Feature>,
    joiner: Joiner<Parts>,
}

impl Joined {
    pub fn new(model: &ActorModel, capacity: usize) -> anyhow::Result<Joined> {
        Ok(Joined {
            features: features::resolve(&model.feature_names)?,
            joiner: Joiner::new(capacity),
        })
    }

    /// Incomplete steps dropped so far.
    pub fn evicted(&self) -> u64 {
        self.joiner.evicted()
    }

    /// Offers a message; a complete step gives a job, or an error when its state is not
    /// explainable (non-finite features).
    pub fn offer(&mut self, input: Input) -> Option<Result<Job, String>> {
        let key = match &input {
            Input::State(s) => StepKey {
                episode: s.episode,
                step: s.step,
            },
            Input::Preview(p) => StepKey {
                episode: p.episode,
                step: p.step,
            },
            Input::Command(c) => StepKey {
                episode: c.episode,
                step: c.step,
            },
        };
        let p = self.joiner.offer(
            key,
            |p| match input {
                Input::State(s) => p.state = Some(s),
                Input::Preview(x) => p.preview = Some(x),
                Input::Command(c) => p.command = Some(c),
            },
            |p| p.state.is_some() && p.preview.is_some() && p.command.is_some(),
        )?;
        let (state, preview, command) = (p.state?, p.preview?, p.command?);
        Some(match features::values(&self.features, &state, &preview) {
            Ok(raw) => Ok(Job {
                state,
                command,
                raw,
                ready_at: Instant::now(),
            }),
            Err(why) => Err(format!("step {} not explained: {why}", state.step)),
        })
    }
}

/// Explains one job with `explainer` (whose inputs are the model's normalized features).
pub fn explain(
    explainer: &dyn Explainer,
    model: &ActorModel,
    method: &str,
    model_id: &str,
    background_size: usize,
    job: &Job,
) -> Result<ExplanationMsg, String> {
    let start = Instant::now();
    let mut x = vec![0.0; job.raw.len()];
    model.normalize(&job.raw, &mut x);
    let e = explainer
        .explain(&x)
        .map_err(|e| format!("step {}: {e}", job.state.step))?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    Ok(ExplanationMsg {
        header: job.state.header.clone(),
        episode: job.state.episode,
        step: job.state.step,
        method: method.to_string(),
        model_id: model_id.to_string(),
        feature_names: model.feature_names.clone(),
        feature_values: job.raw.clone(),
        feature_values_normalized: x,
        shap_values: e.phi.clone(),
        base_value: e.base_value,
        model_output: e.fx,
        policy_action: job.command.action,
        additivity_residual: e.residual(),
        background_size: background_size as u32,
        compute_time_ms: ms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlshap_node::explain::{background, build, Method, Precision};

    fn inputs(step: u32, v: f64) -> Vec<Input> {
        let s = VehicleState {
            step,
            velocity: v,
            prev_acceleration: 0.5,
            energy_factor: 1.0,
            ..Default::default()
        };
        let p = SpeedLimitPreview {
            step,
            current_limit: 13.9,
            future_limit_1: 33.3,
            future_limit_2: 33.3,
            future_distance_1: 80.0,
            future_distance_2: 150.0,
            horizon: 150.0,
            ..Default::default()
        };
        let c = AccelerationCommand {
            step,
            action: 0.25,
            ..Default::default()
        };
        vec![Input::Command(c), Input::State(s), Input::Preview(p)]
    }

    #[test]
    fn joins_explains_and_is_additive() {
        let model =
            rlshap_node::model::load(Some(&rlshap_node::model::paper_actor_path())).unwrap();
        // A background from a few states around the test state (raw units, 8 features).
        let mut bg_csv = model.feature_names.join(",") + "\n";
        for k in 0..20 {
            let v = k as f64;
            bg_csv += &format!(
                "{v},{},13.9,33.3,33.3,{},150,1\n",
                (k as f64 * 0.3).sin(),
                150.0 - 5.0 * v
            );
        }
        let dir = std::env::temp_dir().join(format!("rlshap-exp-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bg.csv");
        std::fs::write(&path, bg_csv).unwrap();
        let bg = background(&model, Some(&path)).unwrap();
        assert_eq!(bg.len(), 20);
        let ex = build(Method::Exact, &model, &bg, Precision::F64, 0, false).unwrap();
        let mut j = Joined::new(&model, 16).unwrap();
        let mut jobs = Vec::new();
        for i in inputs(3, 10.0) {
            if let Some(r) = j.offer(i) {
                jobs.push(r.unwrap());
            }
        }
        assert_eq!(jobs.len(), 1);
        // The same step again is ignored (explained once).
        assert!(inputs(3, 10.0).into_iter().all(|i| j.offer(i).is_none()));
        let m = explain(ex.as_ref(), &model, "exact", "id", bg.len(), &jobs[0]).unwrap();
        assert_eq!(m.shap_values.len(), 8);
        assert!(
            m.additivity_residual.abs() < 1e-9,
            "{}",
            m.additivity_residual
        );
        assert!((m.model_output - model.act(&jobs[0].raw)).abs() < 1e-5);
        assert_eq!(m.policy_action, 0.25);
        // energy_factor is constant in state and background: Shapley value 0.
        assert_eq!(m.shap_values[7], 0.0);
        // A NaN state is reported, not explained.
        let mut bad = inputs(4, f64::NAN).into_iter();
        let r = bad.find_map(|i| j.offer(i)).unwrap();
        assert!(r.unwrap_err().contains("velocity"));
        std::fs::remove_dir_all(dir).ok();
    }
}
