//! The Rust types and the `.msg` files agree: field names and order (via serde), and types and
//! layout (a value encoded by serde decodes field by field with the schema-driven decoder).

#![allow(clippy::unwrap_used)]

use rlshap_msgs::cdr::{decode, decode_dynamic, encode, Value};
use rlshap_msgs::registry::{Registry, EMBEDDED};
use rlshap_msgs::*;

/// Field names in declaration order, as serde sees the struct.
fn serde_fields<T: RosMsg + Default>() -> Vec<String> {
    let v = serde_json::to_value(T::default()).unwrap();
    // serde_json sorts object keys; recover the declaration order from the serialized text.
    let text = serde_json::to_string(&T::default()).unwrap();
    let mut names: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    names.sort_by_key(|n| text.find(&format!("\"{n}\":")).unwrap());
    names
}

fn msg_fields(t: &str) -> Vec<String> {
    Registry::builtin()
        .get(t)
        .unwrap()
        .fields
        .iter()
        .map(|f| f.name.clone())
        .collect()
}

fn check<T: RosMsg + Default + PartialEq>(sample: T) {
    assert_eq!(
        serde_fields::<T>(),
        msg_fields(T::TYPE_NAME),
        "{}",
        T::TYPE_NAME
    );
    let bytes = encode(&sample).unwrap();
    let back: T = decode(&bytes).unwrap();
    assert_eq!(back, sample, "serde round trip of {}", T::TYPE_NAME);
    let dynamic = decode_dynamic(Registry::builtin(), T::TYPE_NAME, &bytes).unwrap();
    // Compare leaf by leaf with the serde view of the sample.
    let json = serde_json::to_value(&sample).unwrap();
    compare(&dynamic, &json, T::TYPE_NAME);
    // Every strict prefix is rejected as truncated (no panic).
    for cut in [0, 3, 4, bytes.len() / 2, bytes.len().saturating_sub(9)] {
        if cut < bytes.len() && cut + 8 <= bytes.len() {
            assert!(
                decode_dynamic(Registry::builtin(), T::TYPE_NAME, &bytes[..cut]).is_err(),
                "{} cut at {cut}",
                T::TYPE_NAME
            );
            assert!(
                decode::<T>(&bytes[..cut]).is_err() || cut == 0,
                "{} cut at {cut}",
                T::TYPE_NAME
            );
        }
    }
}

fn compare(v: &Value, j: &serde_json::Value, path: &str) {
    match (v, j) {
        (Value::Struct(fields), serde_json::Value::Object(m)) => {
            assert_eq!(fields.len(), m.len(), "{path}");
            for (name, fv) in fields {
                compare(fv, &m[name], &format!("{path}.{name}"));
            }
        }
        (Value::Array(a), serde_json::Value::Array(b)) => {
            assert_eq!(a.len(), b.len(), "{path}");
            for (k, (x, y)) in a.iter().zip(b).enumerate() {
                compare(x, y, &format!("{path}[{k}]"));
            }
        }
        (Value::String(s), serde_json::Value::String(t)) => assert_eq!(s, t, "{path}"),
        (Value::Bool(a), serde_json::Value::Bool(b)) => assert_eq!(a, b, "{path}"),
        (x, serde_json::Value::Number(n)) => {
            assert_eq!(x.as_f64().unwrap(), n.as_f64().unwrap(), "{path}");
            // Integer fields decode as integers, floats as floats.
            assert_eq!(matches!(x, Value::Float(_)), n.is_f64(), "{path}");
        }
        (x, y) => panic!("{path}: {x:?} vs {y:?}"),
    }
}

fn header(k: u32) -> Header {
    Header {
        stamp: Time {
            sec: 12 + k as i32,
            nanosec: 345_000_000,
        },
        frame_id: format!("map{k}"),
    }
}

#[test]
fn every_message_type_agrees_with_its_msg_file() {
    check(Time {
        sec: -3,
        nanosec: 999_999_999,
    });
    check(header(0));
    check(Clock {
        clock: Time {
            sec: 5,
            nanosec: 100_000_000,
        },
    });
    check(KeyValue {
        key: "k".into(),
        value: "v".into(),
    });
    check(DiagnosticArray {
        header: header(1),
        status: vec![DiagnosticStatus {
            level: DiagnosticStatus::WARN,
            name: "policy_node".into(),
            message: "fallback".into(),
            hardware_id: "".into(),
            values: vec![
                KeyValue {
                    key: "a".into(),
                    value: "1".into(),
                },
                KeyValue {
                    key: "bb".into(),
                    value: "".into(),
                },
            ],
        }],
    });
    check(VehicleState {
        header: header(2),
        episode: 1,
        step: 270,
        position: 512.25,
        velocity: 11.5,
        acceleration: -0.5,
        prev_acceleration: -0.5,
        jerk: 1.5,
        power: -3.25,
        energy: 0.125,
        reward: -1.75,
        reward_forward: -0.5,
        reward_energy: 0.02,
        reward_jerk: -0.25,
        reward_safe: -1.0,
        energy_factor: 1.0,
        speeding: true,
        terminated: false,
        truncated: true,
    });
    check(SpeedLimitPreview {
        header: header(3),
        episode: 2,
        step: 7,
        current_limit: 13.75,
        future_limit_1: 33.25,
        future_limit_2: 11.5,
        future_distance_1: 17.5,
        future_distance_2: 150.0,
        horizon: 150.0,
    });
    check(AccelerationCommand {
        header: header(4),
        episode: 0,
        step: 9,
        action: -0.625,
        model_id: "ddpg-1234abcd".into(),
        fallback: true,
    });
    check(Explanation {
        header: header(5),
        episode: 0,
        step: 270,
        method: "exact".into(),
        model_id: "m".into(),
        feature_names: vec!["velocity".into(), "prev_acceleration".into()],
        feature_values: vec![11.25, -0.5],
        feature_values_normalized: vec![0.25, 0.5],
        shap_values: vec![-0.75, 0.125],
        base_value: 0.0625,
        model_output: -0.5625,
        policy_action: -0.5625,
        additivity_residual: 1.5e-9,
        background_size: 100,
        compute_time_ms: 12.5,
        status: Explanation::STATUS_OUTSIDE_TRAINING_RANGE,
        status_detail: "outside the training range: velocity = 41.2 m/s".into(),
    });
    check(MonitorEvent {
        header: header(6),
        episode: 0,
        step: 300,
        rule_id: "speeding_velocity_pushes_up".into(),
        kind: MonitorEvent::FIRED,
        severity: MonitorEvent::ERROR,
        margin: 0.25,
        message: "speeding".into(),
        features: vec!["velocity".into(), "current_speed_limit".into()],
    });
    assert_eq!(EMBEDDED.len(), 11);
}

#[test]
fn schemas_and_hashes_exist_for_every_type() {
    for (name, _) in EMBEDDED {
        let s = schema_text(name).unwrap();
        let r = Registry::from_schema(name, &s).unwrap();
        assert_eq!(r.get(name).unwrap(), Registry::builtin().get(name).unwrap());
        assert_eq!(
            rlshap_msgs::registry::Registry::builtin()
                .dependencies(name)
                .unwrap()
                .len(),
            r.dependencies(name).unwrap().len()
        );
        assert!(type_hash(name).unwrap().len() == 7 + 64);
    }
    assert!(type_hash("nope/msg/Nope").is_err());
}

#[test]
fn bad_payloads_are_errors() {
    let reg = Registry::builtin();
    assert!(decode_dynamic(reg, "longicontrol_msgs/msg/VehicleState", &[]).is_err());
    assert!(decode_dynamic(
        reg,
        "longicontrol_msgs/msg/VehicleState",
        &[9, 9, 0, 0, 1, 2]
    )
    .is_err());
    // A sequence count far beyond the payload: an error, no huge allocation, no panic.
    let mut b = encode(&Explanation {
        feature_names: vec!["v".into()],
        ..Default::default()
    })
    .unwrap();
    let pos = b
        .windows(8)
        .position(|w| w == [1, 0, 0, 0, 2, 0, 0, 0])
        .unwrap(); // count 1, len 2 ("v\0")
    b[pos..pos + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(decode_dynamic(reg, "longicontrol_msgs/msg/Explanation", &b).is_err());
    assert!(decode::<Explanation>(&b).is_err());
    assert!(decode_dynamic(
        reg,
        "longicontrol_msgs/msg/Nope",
        &encode(&Time::default()).unwrap()
    )
    .is_err());
}

#[test]
fn explanations_recorded_before_the_status_field_still_decode() {
    /// `Explanation` as earlier versions wrote it (no `status`, `status_detail`).
    #[derive(serde::Serialize)]
    struct Old {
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
    let old = encode(&Old {
        header: header(1),
        episode: 2,
        step: 3,
        method: "exact".into(),
        model_id: "m".into(),
        feature_names: vec!["velocity".into()],
        feature_values: vec![4.0],
        feature_values_normalized: vec![0.1],
        shap_values: vec![0.5],
        base_value: 0.25,
        model_output: 0.75,
        policy_action: 0.75,
        additivity_residual: 0.0,
        background_size: 9,
        compute_time_ms: 1.5,
    })
    .unwrap();
    let e = Explanation::decode_cdr(&old).unwrap();
    assert_eq!(
        (e.step, e.shap_values.clone(), e.compute_time_ms),
        (3, vec![0.5], 1.5)
    );
    assert_eq!(
        (e.status, e.status_detail.as_str()),
        (Explanation::STATUS_OK, "")
    );
    // A current payload keeps its status; garbage is still an error.
    let now = Explanation {
        status: Explanation::STATUS_OUTSIDE_TRAINING_RANGE,
        status_detail: "outside the training range: velocity = 41.2 m/s".into(),
        ..e
    };
    assert_eq!(
        Explanation::decode_cdr(&encode(&now).unwrap()).unwrap(),
        now
    );
    assert!(Explanation::decode_cdr(&old[..old.len() / 2]).is_err());
}
