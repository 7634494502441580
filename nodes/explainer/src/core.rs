//! The explainer without DDS: joins state, preview and command of a step, checks the state
//! against the plausibility envelope, explains the actor's action at that state, and builds
//! the message. Implausible states are not explained; plausible ones outside the training range
//! are, with the explanation's status saying so. State jumps are accepted and counted.

use rlshap_msgs::{
    AccelerationCommand, Explanation as ExplanationMsg, SpeedLimitPreview, VehicleState,
};
use rlshap_nn::model::ActorModel;
use rlshap_node::{features, Joiner, StepKey};
use rlshap_shap::Explainer;
use rlshap_sim::envelope::{Continuity, Envelope, StepTracker, Verdict};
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
    /// The explanation's status ([`ExplanationMsg::STATUS_OK`], …) and why.
    pub status: u8,
    pub status_detail: String,
    pub ready_at: Instant,
}

pub struct Joined {
    features: Vec<Feature>,
    joiner: Joiner<Parts>,
    envelope: Envelope,
    tracker: StepTracker,
    jump: Option<String>,
}

impl Joined {
    pub fn new(model: &ActorModel, capacity: usize) -> anyhow::Result<Joined> {
        let features = features::resolve(&model.feature_names)?;
        let envelope = features::envelope(&features, model)?;
        Ok(Joined {
            features,
            joiner: Joiner::new(capacity),
            envelope,
            tracker: StepTracker::default(),
            jump: None,
        })
    }

    /// Incomplete steps dropped so far.
    pub fn evicted(&self) -> u64 {
        self.joiner.evicted()
    }

    /// State jumps seen so far (accepted: restarts happen).
    pub fn jumps(&self) -> u64 {
        self.tracker.jumps
    }

    /// The latest jump since the last call, described.
    pub fn take_jump(&mut self) -> Option<String> {
        self.jump.take()
    }

    /// Offers a message; a complete step gives a job, or an error when its state is not
    /// explainable (outside the plausibility envelope, or a non-finite or out-of-range command).
    pub fn offer(&mut self, input: Input) -> Option<Result<Job, String>> {
        if let Input::State(s) = &input {
            let last = self.tracker.last();
            if self.tracker.observe(s.episode, s.step) == Continuity::Jump {
                let (e, k) = last.unwrap_or_default();
                self.jump = Some(format!(
                    "the state jumped from episode {e} step {k} to episode {} step {} \
                     (accepted; {} jumps so far)",
                    s.episode, s.step, self.tracker.jumps
                ));
                // A restart begins again at earlier steps: explain them again.
                if (s.episode, s.step) < (e, k) {
                    self.joiner.reset();
                }
            }
        }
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
        let at = format!("episode {} step {}", state.episode, state.step);
        let a = command.action;
        if !(a.is_finite() && (-1.0..=1.0).contains(&a)) {
            return Some(Err(format!(
                "{at} not explained: the command's action {a} is not in [-1, 1]"
            )));
        }
        let raw = features::raw_values(&self.features, &state, &preview);
        let verdict = self.envelope.check(&raw, preview.horizon);
        let detail = verdict.describe().unwrap_or_default();
        Some(match verdict {
            Verdict::Implausible(_) => Err(format!("{at} not explained: {detail}")),
            Verdict::Nominal => Ok(Job {
                state,
                command,
                raw,
                status: ExplanationMsg::STATUS_OK,
                status_detail: String::new(),
                ready_at: Instant::now(),
            }),
            Verdict::OutsideTraining(_) => Ok(Job {
                state,
                command,
                raw,
                status: ExplanationMsg::STATUS_OUTSIDE_TRAINING_RANGE,
                status_detail: detail,
                ready_at: Instant::now(),
            }),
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
        status: job.status,
        status_detail: job.status_detail.clone(),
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
        // Impossible values are refused naming the feature; a NaN command too.
        let mut bad = inputs(5, -1e308).into_iter();
        let r = bad.find_map(|i| j.offer(i)).unwrap().unwrap_err();
        assert!(r.contains("implausible input: velocity = -1"), "{r}");
        let mut nan_cmd = inputs(6, 10.0);
        if let Input::Command(c) = &mut nan_cmd[0] {
            c.action = f64::NAN;
        }
        let r = nan_cmd.into_iter().find_map(|i| j.offer(i)).unwrap();
        assert!(r.unwrap_err().contains("action NaN"));
        // Outside the training range: explained, and the message says so.
        let job = inputs(7, 41.2)
            .into_iter()
            .find_map(|i| j.offer(i))
            .unwrap()
            .unwrap();
        let m = explain(ex.as_ref(), &model, "exact", "id", bg.len(), &job).unwrap();
        assert_eq!(m.status, ExplanationMsg::STATUS_OUTSIDE_TRAINING_RANGE);
        assert_eq!(
            m.status_detail,
            "outside the training range: velocity = 41.2 m/s"
        );
        assert!(m.shap_values.iter().all(|x| x.is_finite()));
        assert_eq!(j.jumps(), 0);
        // A restart at step 0 is a jump, accepted: step 0 is explained again.
        let mut restart = inputs(0, 10.0);
        restart.rotate_left(1); // the state first
        let again = restart.into_iter().find_map(|i| j.offer(i));
        assert!(again.is_some_and(|r| r.is_ok()));
        assert_eq!(j.jumps(), 1);
        assert!(j.take_jump().unwrap().contains("to episode 0 step 0"));
        std::fs::remove_dir_all(dir).ok();
    }
}
