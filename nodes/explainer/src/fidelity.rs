//! Fidelity checks on published explanations, without DDS: DeepSHAP's cancellation warning
//! (every step, from the explanation alone) and the audit (exact values on a deterministic
//! share of the steps beside a fast method, the gap measured). Both mark the explanation's
//! status and are summed up for `/diagnostics`.

use rlshap_fidelity::cancel;
use rlshap_msgs::Explanation as ExplanationMsg;
use rlshap_shap::Explainer;
use std::sync::Mutex;

/// Default audit gap (max |Δφ| of a step) above which the audited explanation is marked low
/// fidelity and `/diagnostics` warns.
pub const DEFAULT_AUDIT_MAX_GAP: f64 = 0.05;

/// The audit: every `every`-th step (by step number, so a lockstep run stays deterministic) is
/// explained by `exact` too.
pub struct Audit {
    pub every: u32,
    pub exact: Box<dyn Explainer + Send>,
    pub max_gap: f64,
}

impl Audit {
    /// Steps between audits for a share in (0, 1]: `round(1 / share)`.
    pub fn every_for_share(share: f64) -> Option<u32> {
        (share.is_finite() && share > 0.0 && share <= 1.0).then(|| (1.0 / share).round() as u32)
    }
}

/// Running totals for `/diagnostics`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FidelityStats {
    /// Explanations marked [`ExplanationMsg::STATUS_LOW_FIDELITY`].
    pub low_fidelity: u64,
    /// Of them, by the cancellation warning.
    pub cancelling: u64,
    pub audited: u64,
    /// Mean and largest max |Δφ| over the audited steps.
    pub audit_gap_sum: f64,
    pub audit_gap_max: f64,
    /// The latest low-fidelity note ("episode E step S: …").
    pub last_note: Option<String>,
}

impl FidelityStats {
    pub fn audit_gap_mean(&self) -> f64 {
        if self.audited == 0 {
            0.0
        } else {
            self.audit_gap_sum / self.audited as f64
        }
    }
}

/// The checks of one explainer_node.
pub struct FidelityChecks {
    /// The method is DeepSHAP: check every explanation for cancellation.
    pub deep: bool,
    /// DeepSHAP's check compares with this estimate of exact values (the amortized explainer)
    /// when there is one; otherwise it uses the cancelled mass.
    pub estimate: Option<Box<dyn Explainer + Send>>,
    pub audit: Option<Audit>,
    stats: Mutex<FidelityStats>,
}

impl FidelityChecks {
    pub fn new(
        deep: bool,
        estimate: Option<Box<dyn Explainer + Send>>,
        audit: Option<Audit>,
    ) -> Self {
        FidelityChecks {
            deep,
            estimate,
            audit,
            stats: Mutex::new(FidelityStats::default()),
        }
    }

    /// Whether any check runs.
    pub fn active(&self) -> bool {
        self.deep || self.audit.is_some()
    }

    pub fn stats(&self) -> FidelityStats {
        self.stats.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Checks `msg` (its `feature_values_normalized` are the explained state) and marks its
    /// status; returns the note of a low-fidelity finding.
    pub fn apply(&self, msg: &mut ExplanationMsg) -> Option<String> {
        let mut notes = Vec::new();
        let mut low = false;
        let mut cancelling = false;
        if self.deep {
            let e = rlshap_shap::Explanation {
                base_value: msg.base_value,
                fx: msg.model_output,
                phi: msg.shap_values.clone(),
            };
            let warning = match &self.estimate {
                Some(est) => match est.explain(&msg.feature_values_normalized) {
                    Ok(r) => cancel::check_against(&e, &r, &msg.feature_names),
                    Err(err) => Some(format!("the estimate of exact values failed: {err}")),
                },
                None => cancel::check(&e, &msg.feature_names),
            };
            if let Some(w) = warning {
                notes.push(w);
                low = true;
                cancelling = true;
            }
        }
        let mut gap = None;
        if let Some(a) = &self.audit {
            if a.every > 0 && msg.step % a.every == 0 {
                match a.exact.explain(&msg.feature_values_normalized) {
                    Ok(exact) => {
                        let (g, i) = msg
                            .shap_values
                            .iter()
                            .zip(&exact.phi)
                            .map(|(p, q)| (p - q).abs())
                            .enumerate()
                            .fold(
                                (0.0f64, 0usize),
                                |best, (i, d)| {
                                    if d > best.0 {
                                        (d, i)
                                    } else {
                                        best
                                    }
                                },
                            );
                        msg.status |= ExplanationMsg::STATUS_AUDITED;
                        let name = msg.feature_names.get(i).map_or("?", String::as_str);
                        let text = format!("audited against exact: max |Δφ| = {g:.4} ({name})");
                        if g > a.max_gap {
                            low = true;
                            notes.push(format!("{text} > {}", a.max_gap));
                        } else {
                            notes.push(text);
                        }
                        gap = Some(g);
                    }
                    Err(e) => notes.push(format!("audit failed: {e}")),
                }
            }
        }
        if low {
            msg.status |= ExplanationMsg::STATUS_LOW_FIDELITY;
        }
        if !notes.is_empty() {
            let extra = notes.join("; ");
            msg.status_detail = if msg.status_detail.is_empty() {
                extra
            } else {
                format!("{}; {extra}", msg.status_detail)
            };
        }
        let note = low.then(|| {
            format!(
                "episode {} step {}: {}",
                msg.episode, msg.step, msg.status_detail
            )
        });
        let mut s = self.stats.lock().unwrap_or_else(|p| p.into_inner());
        if low {
            s.low_fidelity += 1;
            s.last_note = note.clone();
        }
        if cancelling {
            s.cancelling += 1;
        }
        if let Some(g) = gap {
            s.audited += 1;
            s.audit_gap_sum += g;
            s.audit_gap_max = s.audit_gap_max.max(g);
        }
        note
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlshap_node::explain::{background, build, Method, Precision};

    /// The shipped actor's state 342 of the paper route (v = 11.56 m/s, limit 11.11 m/s,
    /// prev_acceleration −3.0): DeepSHAP cancels and is flagged; the audit measures the gap.
    #[test]
    fn deep_at_the_cancelling_state_is_flagged_and_audited() {
        let model = rlshap_node::model::load(None).unwrap();
        let bg = background(&model, None).unwrap();
        let deep = build(Method::Deep, &model, &bg, Precision::F64, 0, false).unwrap();
        let exact = build(Method::Exact, &model, &bg, Precision::F64, 0, false).unwrap();
        let raw = crate::fidelity::tests::state_342();
        let mut x = vec![0.0; raw.len()];
        model.normalize(&raw, &mut x);
        let e = deep.explain(&x).unwrap();
        let mut msg = ExplanationMsg {
            step: 340,
            feature_names: model.feature_names.clone(),
            feature_values: raw.clone(),
            feature_values_normalized: x.clone(),
            shap_values: e.phi.clone(),
            base_value: e.base_value,
            model_output: e.fx,
            ..Default::default()
        };
        let checks = FidelityChecks::new(
            true,
            None,
            Some(Audit {
                every: 20,
                exact,
                max_gap: DEFAULT_AUDIT_MAX_GAP,
            }),
        );
        let note = checks.apply(&mut msg).expect("low fidelity");
        assert_eq!(
            msg.status,
            ExplanationMsg::STATUS_LOW_FIDELITY | ExplanationMsg::STATUS_AUDITED
        );
        assert!(note.contains("attributions cancel"), "{note}");
        assert!(
            msg.status_detail.contains("audited against exact"),
            "{}",
            msg.status_detail
        );
        let s = checks.stats();
        assert_eq!((s.low_fidelity, s.cancelling, s.audited), (1, 1, 1));
        assert!(s.audit_gap_max > 1.0, "{}", s.audit_gap_max);
        // An exact explanation of the same state passes the cancellation check; a step that is
        // not a multiple of 20 is not audited.
        let ex = build(Method::Exact, &model, &bg, Precision::F64, 0, false)
            .unwrap()
            .explain(&x)
            .unwrap();
        let mut ok = ExplanationMsg {
            step: 341,
            shap_values: ex.phi,
            ..msg.clone()
        };
        ok.status = 0;
        ok.status_detail.clear();
        assert!(checks.apply(&mut ok).is_none());
        assert_eq!(ok.status, ExplanationMsg::STATUS_OK);
        // With the embedded amortized explainer as the estimate of exact values: flagged too.
        let am =
            rlshap_fidelity::AmortizedModel::from_bytes(rlshap_node::model::EMBEDDED_AMORTIZED)
                .unwrap();
        let est = rlshap_fidelity::AmortizedExplainer::new(
            &model.actor,
            &model.model_id(),
            &bg,
            am,
            false,
        )
        .unwrap();
        let with_estimate = FidelityChecks::new(true, Some(Box::new(est)), None);
        let mut m2 = ExplanationMsg {
            status: 0,
            status_detail: String::new(),
            shap_values: e.phi.clone(),
            ..msg.clone()
        };
        let note = with_estimate.apply(&mut m2).expect("flagged");
        assert!(note.contains("from the amortized estimate"), "{note}");
        assert_eq!(m2.status, ExplanationMsg::STATUS_LOW_FIDELITY);
    }

    /// The raw state 342 (shipped actor on the paper route, steps from 0).
    pub fn state_342() -> Vec<f64> {
        let model = rlshap_node::model::load(None).unwrap();
        let feats = rlshap_fidelity::collect::actor_features(&model).unwrap();
        let mut env = rlshap_sim::Env::fixed(
            rlshap_sim::Track::preset("paper").unwrap(),
            rlshap_sim::EnvConfig::default(),
        );
        let mut obs = env.reset();
        let mut raw = vec![0.0; feats.len()];
        for _ in 0..342 {
            obs.select_raw(&feats, &mut raw);
            obs = env.step(model.act(&raw)).obs;
        }
        obs.select_raw(&feats, &mut raw);
        assert!(
            (raw[0] - 11.56).abs() < 0.01 && (raw[1] + 3.0).abs() < 0.01,
            "{raw:?}"
        );
        raw
    }
}
