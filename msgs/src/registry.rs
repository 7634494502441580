//! Message definitions by type name: the embedded ones, or those parsed from an MCAP
//! `ros2msg` schema.

use crate::idl::{self, BaseType, MsgDef};
use crate::MsgError;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The `.msg` texts embedded in the crate: the interface package's and the standard ones.
pub const EMBEDDED: [(&str, &str); 11] = [
    (
        "longicontrol_msgs/msg/VehicleState",
        include_str!("../msg/VehicleState.msg"),
    ),
    (
        "longicontrol_msgs/msg/SpeedLimitPreview",
        include_str!("../msg/SpeedLimitPreview.msg"),
    ),
    (
        "longicontrol_msgs/msg/AccelerationCommand",
        include_str!("../msg/AccelerationCommand.msg"),
    ),
    (
        "longicontrol_msgs/msg/Explanation",
        include_str!("../msg/Explanation.msg"),
    ),
    (
        "longicontrol_msgs/msg/MonitorEvent",
        include_str!("../msg/MonitorEvent.msg"),
    ),
    (
        "std_msgs/msg/Header",
        include_str!("../ros/std_msgs/Header.msg"),
    ),
    (
        "builtin_interfaces/msg/Time",
        include_str!("../ros/builtin_interfaces/Time.msg"),
    ),
    (
        "rosgraph_msgs/msg/Clock",
        include_str!("../ros/rosgraph_msgs/Clock.msg"),
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        include_str!("../ros/diagnostic_msgs/DiagnosticArray.msg"),
    ),
    (
        "diagnostic_msgs/msg/DiagnosticStatus",
        include_str!("../ros/diagnostic_msgs/DiagnosticStatus.msg"),
    ),
    (
        "diagnostic_msgs/msg/KeyValue",
        include_str!("../ros/diagnostic_msgs/KeyValue.msg"),
    ),
];

/// A set of parsed definitions with their texts.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    defs: BTreeMap<String, (MsgDef, String)>,
}

impl Registry {
    /// The embedded definitions (parsed once).
    pub fn builtin() -> &'static Registry {
        static REG: OnceLock<Registry> = OnceLock::new();
        REG.get_or_init(|| {
            let mut r = Registry::default();
            for (name, text) in EMBEDDED {
                // The embedded texts are checked by the tests.
                if let Ok(def) = idl::parse(name, text) {
                    r.defs.insert(name.to_string(), (def, text.to_string()));
                }
            }
            r
        })
    }

    /// Parses an MCAP `ros2msg` schema: the root text, then `MSG: pkg/Name` sections separated
    /// by lines of `=`.
    pub fn from_schema(root_type: &str, schema: &str) -> Result<Registry, MsgError> {
        let mut r = Registry::default();
        let mut name = root_type.to_string();
        let mut text = String::new();
        let flush = |name: &str, text: &str, r: &mut Registry| -> Result<(), MsgError> {
            let def = idl::parse(name, text)?;
            r.defs.insert(name.to_string(), (def, text.to_string()));
            Ok(())
        };
        for line in schema.lines() {
            if line.len() >= 10 && line.chars().all(|c| c == '=') {
                flush(&name, &text, &mut r)?;
                text.clear();
                name.clear();
                continue;
            }
            if name.is_empty() {
                if let Some(n) = line.strip_prefix("MSG: ") {
                    name = qualify(n.trim());
                    continue;
                }
                if line.trim().is_empty() {
                    continue;
                }
                return Err(MsgError::Parse {
                    type_name: root_type.to_string(),
                    line: 0,
                    message: "schema section without a 'MSG: name' line".into(),
                });
            }
            text.push_str(line);
            text.push('\n');
        }
        if !name.is_empty() {
            flush(&name, &text, &mut r)?;
        }
        r.check_closed(root_type)?;
        Ok(r)
    }

    /// Every nested type of `root` must be defined.
    fn check_closed(&self, root: &str) -> Result<(), MsgError> {
        for dep in self.dependencies(root)? {
            self.get(&dep)?;
        }
        Ok(())
    }

    /// The parsed definition of a type.
    pub fn get(&self, type_name: &str) -> Result<&MsgDef, MsgError> {
        self.defs
            .get(&qualify(type_name))
            .map(|(d, _)| d)
            .ok_or_else(|| MsgError::UnknownType(type_name.to_string()))
    }

    /// The `.msg` text of a type.
    pub fn text(&self, type_name: &str) -> Result<&str, MsgError> {
        self.defs
            .get(&qualify(type_name))
            .map(|(_, t)| t.as_str())
            .ok_or_else(|| MsgError::UnknownType(type_name.to_string()))
    }

    /// All nested types `root` uses, transitively, depth-first in field order, each once.
    pub fn dependencies(&self, root: &str) -> Result<Vec<String>, MsgError> {
        let mut out = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        self.collect(&qualify(root), &mut out, &mut seen, 0)?;
        Ok(out)
    }

    fn collect(
        &self,
        t: &str,
        out: &mut Vec<String>,
        seen: &mut std::collections::BTreeSet<String>,
        depth: usize,
    ) -> Result<(), MsgError> {
        if depth > 32 {
            return Err(MsgError::Parse {
                type_name: t.to_string(),
                line: 0,
                message: "message definitions nest too deeply (recursive?)".into(),
            });
        }
        for f in &self.get(t)?.fields {
            if let BaseType::Nested(n) = &f.ty.base {
                if seen.insert(n.clone()) {
                    out.push(n.clone());
                    self.collect(n, out, seen, depth + 1)?;
                }
            }
        }
        Ok(())
    }
}

/// `pkg/Name` or `pkg/msg/Name` → `pkg/msg/Name`.
pub fn qualify(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>()[..] {
        [p, n] => format!("{p}/msg/{n}"),
        _ => name.to_string(),
    }
}

/// `pkg/msg/Name` → `pkg/Name` (the spelling of schema section headers and field types).
pub fn short(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>()[..] {
        [p, "msg", n] => format!("{p}/{n}"),
        _ => name.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_definitions_all_parse() {
        for (name, text) in EMBEDDED {
            idl::parse(name, text).unwrap();
        }
        assert_eq!(Registry::builtin().defs.len(), EMBEDDED.len());
        let deps = Registry::builtin()
            .dependencies("diagnostic_msgs/msg/DiagnosticArray")
            .unwrap();
        assert_eq!(
            deps,
            [
                "std_msgs/msg/Header",
                "builtin_interfaces/msg/Time",
                "diagnostic_msgs/msg/DiagnosticStatus",
                "diagnostic_msgs/msg/KeyValue"
            ]
        );
    }
}
