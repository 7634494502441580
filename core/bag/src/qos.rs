//! The QoS profile YAML that rosbag2 stores per topic (`offered_qos_profiles`).

/// The `offered_qos_profiles` YAML that Jazzy writes for a publisher with the given history
/// depth, reliability and durability (infinite deadline, lifespan and lease).
pub fn offered_qos_yaml(depth: usize, reliable: bool, transient_local: bool) -> String {
    let inf = "\n    sec: 9223372036\n    nsec: 854775807";
    format!(
        "- history: keep_last\n  depth: {depth}\n  reliability: {}\n  durability: {}\n  deadline:{inf}\n  lifespan:{inf}\n  liveliness: automatic\n  liveliness_lease_duration:{inf}\n  avoid_ros_namespace_conventions: false",
        if reliable { "reliable" } else { "best_effort" },
        if transient_local { "transient_local" } else { "volatile" },
    )
}
