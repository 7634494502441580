//! Serde types, field for field as the `.msg` files (checked by the tests against the parsed
//! definitions). CDR maps them one to one: `byte` → `u8`, `float64[]` → `Vec<f64>`, …

use crate::RosMsg;
use serde::{Deserialize, Serialize};

macro_rules! ros_msg {
    ($t:ty, $name:literal) => {
        impl RosMsg for $t {
            const TYPE_NAME: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, PartialOrd, Ord)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_nanos(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn to_nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `rosgraph_msgs/msg/Clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

/// `longicontrol_msgs/msg/VehicleState` (see `msgs/msg/VehicleState.msg` for units).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct VehicleState {
    pub header: Header,
    pub episode: u32,
    pub step: u32,
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
    pub prev_acceleration: f64,
    pub jerk: f64,
    pub power: f64,
    pub energy: f64,
    pub reward: f64,
    pub reward_forward: f64,
    pub reward_energy: f64,
    pub reward_jerk: f64,
    pub reward_safe: f64,
    pub energy_factor: f64,
    pub speeding: bool,
    pub terminated: bool,
    pub truncated: bool,
}

/// `longicontrol_msgs/msg/SpeedLimitPreview`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SpeedLimitPreview {
    pub header: Header,
    pub episode: u32,
    pub step: u32,
    pub current_limit: f64,
    pub future_limit_1: f64,
    pub future_limit_2: f64,
    pub future_distance_1: f64,
    pub future_distance_2: f64,
    pub horizon: f64,
}

/// `longicontrol_msgs/msg/AccelerationCommand`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AccelerationCommand {
    pub header: Header,
    pub episode: u32,
    pub step: u32,
    pub action: f64,
    pub model_id: String,
    pub fallback: bool,
}

/// `longicontrol_msgs/msg/Explanation`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Explanation {
    pub header: Header,
    pub episode: u32,
    pub step: u32,
    pub method: String,
    pub model_id: String,
    pub feature_names: Vec<String>,
    pub feature_values: Vec<f64>,
    pub feature_values_normalized: Vec<f64>,
    pub shap_values: Vec<f64>,
    pub base_value: f64,
    pub model_output: f64,
    pub policy_action: f64,
    pub additivity_residual: f64,
    pub background_size: u32,
    pub compute_time_ms: f64,
    /// Bit flags ([`Explanation::STATUS_OK`], [`Explanation::STATUS_OUTSIDE_TRAINING_RANGE`],
    /// [`Explanation::STATUS_LOW_FIDELITY`], [`Explanation::STATUS_AUDITED`]).
    pub status: u8,
    /// Why `status` is not OK, one line; empty when OK.
    pub status_detail: String,
}

impl Explanation {
    /// Nothing to note.
    pub const STATUS_OK: u8 = 0;
    /// The state is plausible but outside the model's training bounds: the explanation
    /// extrapolates.
    pub const STATUS_OUTSIDE_TRAINING_RANGE: u8 = 1;
    /// The values are known or likely to be far from exact Shapley values: DeepSHAP's
    /// attributions cancel, or the audit measured a gap above its threshold.
    pub const STATUS_LOW_FIDELITY: u8 = 2;
    /// This step was also explained exactly (the audit); the gap is in `status_detail`.
    pub const STATUS_AUDITED: u8 = 4;

    /// Decodes a CDR payload, also one recorded before `status` and `status_detail` existed
    /// (then the status is OK and the detail empty).
    pub fn decode_cdr(bytes: &[u8]) -> Result<Explanation, crate::MsgError> {
        match crate::cdr::decode::<Explanation>(bytes) {
            Ok(e) => Ok(e),
            Err(err) => match crate::cdr::decode::<ExplanationV1>(bytes) {
                Ok(v1) => Ok(v1.into()),
                Err(_) => Err(err),
            },
        }
    }
}

/// The layout of `Explanation` before the status fields (bags recorded by earlier versions).
#[derive(Deserialize)]
struct ExplanationV1 {
    header: Header,
    episode: u32,
    step: u32,
    method: String,
    model_id: String,
    feature_names: Vec<String>,
    feature_values: Vec<f64>,
    feature_values_normalized: Vec<f64>,
    shap_values: Vec<f64>,
    base_value: f64,
    model_output: f64,
    policy_action: f64,
    additivity_residual: f64,
    background_size: u32,
    compute_time_ms: f64,
}

impl From<ExplanationV1> for Explanation {
    fn from(e: ExplanationV1) -> Explanation {
        Explanation {
            header: e.header,
            episode: e.episode,
            step: e.step,
            method: e.method,
            model_id: e.model_id,
            feature_names: e.feature_names,
            feature_values: e.feature_values,
            feature_values_normalized: e.feature_values_normalized,
            shap_values: e.shap_values,
            base_value: e.base_value,
            model_output: e.model_output,
            policy_action: e.policy_action,
            additivity_residual: e.additivity_residual,
            background_size: e.background_size,
            compute_time_ms: e.compute_time_ms,
            status: Explanation::STATUS_OK,
            status_detail: String::new(),
        }
    }
}

/// `longicontrol_msgs/msg/MonitorEvent`: an explanation-monitor rule fired or cleared.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MonitorEvent {
    pub header: Header,
    pub episode: u32,
    pub step: u32,
    pub rule_id: String,
    pub kind: u8,
    pub severity: u8,
    pub margin: f64,
    pub message: String,
    pub features: Vec<String>,
}

impl MonitorEvent {
    pub const CLEARED: u8 = 0;
    pub const FIRED: u8 = 1;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
}

ros_msg!(Time, "builtin_interfaces/msg/Time");
ros_msg!(Header, "std_msgs/msg/Header");
ros_msg!(Clock, "rosgraph_msgs/msg/Clock");
ros_msg!(KeyValue, "diagnostic_msgs/msg/KeyValue");
ros_msg!(DiagnosticStatus, "diagnostic_msgs/msg/DiagnosticStatus");
ros_msg!(DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray");
ros_msg!(VehicleState, "longicontrol_msgs/msg/VehicleState");
ros_msg!(SpeedLimitPreview, "longicontrol_msgs/msg/SpeedLimitPreview");
ros_msg!(
    AccelerationCommand,
    "longicontrol_msgs/msg/AccelerationCommand"
);
ros_msg!(Explanation, "longicontrol_msgs/msg/Explanation");
ros_msg!(MonitorEvent, "longicontrol_msgs/msg/MonitorEvent");
