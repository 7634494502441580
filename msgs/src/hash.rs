//! REP-2011 type hashes (`RIHS01_` + SHA-256 of the type description JSON), computed as
//! rosidl (and the `rosbags` package) do.

use crate::idl::{Array, BaseType, FieldType, MsgDef};
use crate::registry::Registry;
use crate::MsgError;
use serde_json::Value;
use sha2::{Digest, Sha256};

fn type_id(t: &FieldType) -> (u32, u32, u32, String) {
    let (inc, capacity) = match t.array {
        Array::None => (0, 0),
        Array::Fixed(n) => (48, n),
        Array::Bounded(n) => (96, n),
        Array::Unbounded => (144, 0),
    };
    let (base, string_capacity, nested) = match &t.base {
        BaseType::Nested(n) => (1, 0, n.clone()),
        BaseType::String(Some(n)) => (21, *n, String::new()),
        b => (
            match b {
                BaseType::Int8 => 2,
                BaseType::UInt8 => 3,
                BaseType::Int16 => 4,
                BaseType::UInt16 => 5,
                BaseType::Int32 => 6,
                BaseType::UInt32 => 7,
                BaseType::Int64 => 8,
                BaseType::UInt64 => 9,
                BaseType::Float32 => 10,
                BaseType::Float64 => 11,
                BaseType::Char => 13,
                BaseType::Bool => 15,
                BaseType::Byte => 16,
                _ => 17, // string
            },
            0,
            String::new(),
        ),
    };
    (inc + base, capacity, string_capacity, nested)
}

/// One type description in Python's `json.dumps` default formatting (`", "` and `": "`
/// separators, keys in rosidl's order), which is what the hash is taken over.
fn describe(def: &MsgDef) -> String {
    let field = |name: &str, (id, cap, scap, nested): (u32, u32, u32, String)| {
        format!(
            "{{\"name\": {}, \"type\": {{\"type_id\": {id}, \"capacity\": {cap}, \"string_capacity\": {scap}, \"nested_type_name\": {}}}}}",
            Value::String(name.to_string()),
            Value::String(nested)
        )
    };
    let fields: Vec<String> = if def.fields.is_empty() {
        vec![field(
            "structure_needs_at_least_one_member",
            (3, 0, 0, String::new()),
        )]
    } else {
        def.fields
            .iter()
            .map(|f| field(&f.name, type_id(&f.ty)))
            .collect()
    };
    format!(
        "{{\"type_name\": {}, \"fields\": [{}]}}",
        Value::String(def.type_name.clone()),
        fields.join(", ")
    )
}

/// The RIHS01 hash of a registered type.
pub fn type_hash(type_name: &str) -> Result<String, MsgError> {
    type_hash_in(Registry::builtin(), type_name)
}

/// [`type_hash`] over a given registry.
pub fn type_hash_in(reg: &Registry, type_name: &str) -> Result<String, MsgError> {
    let root = reg.get(type_name)?;
    let mut deps = reg.dependencies(type_name)?;
    deps.sort();
    let refs: Vec<String> = deps
        .iter()
        .map(|d| reg.get(d).map(describe))
        .collect::<Result<_, _>>()?;
    let s = format!(
        "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
        describe(root),
        refs.join(", ")
    );
    Ok(format!("RIHS01_{:x}", Sha256::digest(s.as_bytes())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_hashes_match_jazzy() {
        // Values of ROS 2 Jazzy (as the rosbags package computes them too).
        assert_eq!(
            type_hash("std_msgs/msg/Header").unwrap(),
            "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"
        );
        assert_eq!(
            type_hash("builtin_interfaces/msg/Time").unwrap(),
            "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"
        );
        assert_eq!(
            type_hash("rosgraph_msgs/msg/Clock").unwrap(),
            "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"
        );
        assert_eq!(
            type_hash("diagnostic_msgs/msg/DiagnosticArray").unwrap(),
            "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"
        );
    }
}
