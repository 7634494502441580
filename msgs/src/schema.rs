//! The `ros2msg` schema text of a type, as rosbag2 writes it into MCAP.

use crate::registry::{short, Registry};
use crate::MsgError;

/// The `ros2msg` schema of a type as rosbag2 writes it into MCAP: the root `.msg` text, then
/// each dependency once, depth-first, as `====…` (80) + `MSG: pkg/Name` + its text.
pub fn schema_text(type_name: &str) -> Result<String, MsgError> {
    schema_text_in(Registry::builtin(), type_name)
}

/// [`schema_text`] over a given registry.
pub fn schema_text_in(reg: &Registry, type_name: &str) -> Result<String, MsgError> {
    let mut out = reg.text(type_name)?.to_string();
    for dep in reg.dependencies(type_name)? {
        if !out.ends_with('\n') {
            out.push('\n');
        }
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(&short(&dep));
        out.push('\n');
        out.push_str(reg.text(&dep)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_round_trips_through_the_registry() {
        let s = schema_text("diagnostic_msgs/msg/DiagnosticArray").unwrap();
        assert!(s.contains("\nMSG: std_msgs/Header\n"));
        assert!(s.contains("\nMSG: builtin_interfaces/Time\n"));
        assert!(s.contains("\nMSG: diagnostic_msgs/KeyValue\n"));
        let r = Registry::from_schema("diagnostic_msgs/msg/DiagnosticArray", &s).unwrap();
        assert_eq!(
            r.get("diagnostic_msgs/msg/DiagnosticStatus").unwrap(),
            Registry::builtin()
                .get("diagnostic_msgs/msg/DiagnosticStatus")
                .unwrap()
        );
        // A schema that lacks a dependency is rejected.
        let cut = s.split("\n====").next().unwrap();
        assert!(Registry::from_schema("diagnostic_msgs/msg/DiagnosticArray", cut).is_err());
    }
}
