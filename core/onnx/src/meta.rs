//! What an ONNX actor must say about its input: the `rlshap.*` metadata properties of the
//! file, or a sidecar JSON file beside it (`FILE.onnx.json`).
//!
//! | metadata key | sidecar key | value | required |
//! |---|---|---|---|
//! | `rlshap.feature_names` | `feature_names` | JSON array of the simulator's feature names, the input order | yes |
//! | `rlshap.input_min` | `input_min` | JSON array of numbers, the min-max normalization bounds | yes |
//! | `rlshap.input_max` | `input_max` | JSON array of numbers | yes |
//! | `rlshap.input_normalized` | `input_normalized` | `true`: the graph takes `(raw − min)/(max − min)`; `false`: the raw values | yes |
//! | `rlshap.feature_units` | `feature_units` | JSON array of unit strings | no |
//! | `rlshap.background_states` | `background_states` | JSON array of rows (raw units), the SHAP background | no |
//! | `rlshap.background_weights` | `background_weights` | JSON array, one weight per row | no |
//! | `rlshap.name` | `name` | model name (default: the file stem) | no |
//!
//! Metadata values are strings (ONNX `metadata_props`), holding JSON; sidecar values are JSON
//! values. A key given in both places must have the same value.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The prefix of every metadata key.
pub const PREFIX: &str = "rlshap.";
/// Keys read (without the prefix), in the order of the table above.
pub const KEYS: [&str; 8] = [
    "feature_names",
    "input_min",
    "input_max",
    "input_normalized",
    "feature_units",
    "background_states",
    "background_weights",
    "name",
];
/// The largest sidecar file read (16 MiB).
const MAX_SIDECAR: u64 = 16 << 20;

/// The metadata of an ONNX actor.
#[derive(Debug, Clone, PartialEq)]
pub struct ActorMeta {
    pub feature_names: Vec<String>,
    pub feature_units: Option<Vec<String>>,
    pub input_min: Vec<f64>,
    pub input_max: Vec<f64>,
    /// The graph takes normalized inputs (else raw values).
    pub input_normalized: bool,
    /// Row-major background states `[K, M]`, raw units.
    pub background: Option<(Vec<f64>, Option<Vec<f64>>)>,
    pub name: Option<String>,
    /// The other metadata properties of the file (not `rlshap.*`).
    pub other: BTreeMap<String, String>,
}

/// The sidecar file of an ONNX file: the same path with `.json` appended.
pub fn sidecar_path(onnx: &Path) -> PathBuf {
    let mut s = onnx.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

const HOW: &str = "add it to the ONNX file's metadata_props as 'rlshap.<key>' or to the sidecar";

fn example(key: &str) -> &'static str {
    match key {
        "feature_names" => {
            "a JSON array of feature names, e.g. [\"velocity\", \"prev_acceleration\", \"current_speed_limit\", ...]"
        }
        "input_min" | "input_max" => "a JSON array of numbers, one per feature",
        "input_normalized" => {
            "true if the graph takes (raw - input_min)/(input_max - input_min), false if it takes raw values"
        }
        _ => "a JSON value",
    }
}

/// Reads the metadata from the file's properties and its sidecar (if present). `Err` is the
/// problem (the caller names the ONNX file).
pub fn read(props: &[(String, String)], onnx_path: &Path) -> Result<ActorMeta, String> {
    let side = sidecar_path(onnx_path);
    let sidecar: Option<serde_json::Map<String, Value>> = match std::fs::metadata(&side) {
        Err(_) => None,
        Ok(md) => {
            if md.len() > MAX_SIDECAR {
                return Err(format!(
                    "sidecar {}: {} bytes, larger than the limit of {MAX_SIDECAR}",
                    side.display(),
                    md.len()
                ));
            }
            let text = std::fs::read_to_string(&side)
                .map_err(|e| format!("sidecar {}: {e}", side.display()))?;
            match serde_json::from_str::<Value>(&text) {
                Ok(Value::Object(m)) => Some(m),
                Ok(_) => return Err(format!("sidecar {}: not a JSON object", side.display())),
                Err(e) => return Err(format!("sidecar {}: {e}", side.display())),
            }
        }
    };
    parse(props, sidecar.as_ref(), &side)
}

/// [`read`] with the sidecar's content given.
pub fn parse(
    props: &[(String, String)],
    sidecar: Option<&serde_json::Map<String, Value>>,
    side: &Path,
) -> Result<ActorMeta, String> {
    let mut from_props: BTreeMap<&str, Value> = BTreeMap::new();
    let mut other = BTreeMap::new();
    for (k, v) in props {
        match k.strip_prefix(PREFIX) {
            Some(key) => {
                let Some(key) = KEYS.iter().find(|x| **x == key) else {
                    return Err(format!(
                        "unknown metadata key '{k}' (known: {})",
                        KEYS.map(|x| format!("{PREFIX}{x}")).join(", ")
                    ));
                };
                if from_props.contains_key(key) {
                    return Err(format!("metadata key '{k}' appears twice"));
                }
                // Strings are taken as they are for `name`; everything else is JSON.
                let val = if *key == "name" {
                    Value::String(v.clone())
                } else {
                    serde_json::from_str(v).map_err(|e| {
                        format!(
                            "metadata key '{k}' is not valid JSON ({}): {e}",
                            example(key)
                        )
                    })?
                };
                from_props.insert(key, val);
            }
            None => {
                other.insert(k.clone(), v.clone());
            }
        }
    }
    if let Some(s) = sidecar {
        if let Some(k) = s.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(format!(
                "sidecar {}: unknown key '{k}' (known: {})",
                side.display(),
                KEYS.join(", ")
            ));
        }
    }
    let get = |key: &str| -> Result<Option<Value>, String> {
        let a = from_props.get(key);
        let b = sidecar.and_then(|s| s.get(key));
        match (a, b) {
            (Some(a), Some(b)) if a != b => Err(format!(
                "'{PREFIX}{key}' in the file's metadata ({a}) and '{key}' in the sidecar {} ({b}) disagree",
                side.display()
            )),
            (Some(v), _) | (None, Some(v)) => Ok(Some(v.clone())),
            (None, None) => Ok(None),
        }
    };
    let required = |key: &str| -> Result<Value, String> {
        get(key)?.ok_or_else(|| {
            format!(
                "metadata key '{PREFIX}{key}' is missing: {HOW} {} as '{key}' ({})",
                side.display(),
                example(key)
            )
        })
    };
    let strings = |key: &str, v: Value| -> Result<Vec<String>, String> {
        serde_json::from_value(v)
            .map_err(|e| format!("'{PREFIX}{key}' must be a JSON array of strings: {e}"))
    };
    let numbers = |key: &str, v: Value| -> Result<Vec<f64>, String> {
        serde_json::from_value(v)
            .map_err(|e| format!("'{PREFIX}{key}' must be a JSON array of numbers: {e}"))
    };
    let feature_names = strings("feature_names", required("feature_names")?)?;
    let input_min = numbers("input_min", required("input_min")?)?;
    let input_max = numbers("input_max", required("input_max")?)?;
    let input_normalized = match required("input_normalized")? {
        Value::Bool(b) => b,
        v => {
            return Err(format!(
                "'{PREFIX}input_normalized' must be true or false, not {v} ({})",
                example("input_normalized")
            ))
        }
    };
    let feature_units = get("feature_units")?
        .map(|v| strings("feature_units", v))
        .transpose()?;
    let m = feature_names.len();
    if m == 0 {
        return Err(format!("'{PREFIX}feature_names' is empty"));
    }
    if input_min.len() != m || input_max.len() != m {
        return Err(format!(
            "'{PREFIX}input_min'/'{PREFIX}input_max' have {}/{} values for {m} feature names",
            input_min.len(),
            input_max.len()
        ));
    }
    if let Some(u) = &feature_units {
        if u.len() != m {
            return Err(format!(
                "'{PREFIX}feature_units' has {} units for {m} feature names",
                u.len()
            ));
        }
    }
    let background = match get("background_states")? {
        None => {
            if get("background_weights")?.is_some() {
                return Err(format!(
                    "'{PREFIX}background_weights' without '{PREFIX}background_states'"
                ));
            }
            None
        }
        Some(v) => {
            let rows: Vec<Vec<f64>> = serde_json::from_value(v).map_err(|e| {
                format!("'{PREFIX}background_states' must be a JSON array of rows of numbers: {e}")
            })?;
            if rows.is_empty() {
                return Err(format!("'{PREFIX}background_states' has no rows"));
            }
            if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != m) {
                return Err(format!(
                    "'{PREFIX}background_states' row {i} has {} values for {m} features",
                    r.len()
                ));
            }
            let weights = get("background_weights")?
                .map(|v| numbers("background_weights", v))
                .transpose()?;
            if let Some(w) = &weights {
                if w.len() != rows.len() {
                    return Err(format!(
                        "'{PREFIX}background_weights' has {} weights for {} rows",
                        w.len(),
                        rows.len()
                    ));
                }
            }
            Some((rows.concat(), weights))
        }
    };
    let name = match get("name")? {
        None => None,
        Some(Value::String(s)) => Some(s),
        Some(v) => return Err(format!("'{PREFIX}name' must be a string, not {v}")),
    };
    Ok(ActorMeta {
        feature_names,
        feature_units,
        input_min,
        input_max,
        input_normalized,
        background,
        name,
        other,
    })
}

/// The metadata properties that describe `meta` (values as [`read`] parses them).
pub fn to_props(meta: &ActorMeta) -> Vec<(String, String)> {
    let mut out = vec![
        (key("feature_names"), json(&meta.feature_names)),
        (key("input_min"), json(&meta.input_min)),
        (key("input_max"), json(&meta.input_max)),
        (key("input_normalized"), meta.input_normalized.to_string()),
    ];
    if let Some(u) = &meta.feature_units {
        out.push((key("feature_units"), json(u)));
    }
    if let Some((states, weights)) = &meta.background {
        let m = meta.feature_names.len().max(1);
        let rows: Vec<&[f64]> = states.chunks(m).collect();
        out.push((key("background_states"), json(&rows)));
        if let Some(w) = weights {
            out.push((key("background_weights"), json(w)));
        }
    }
    if let Some(n) = &meta.name {
        out.push((key("name"), n.clone()));
    }
    out.extend(meta.other.iter().map(|(k, v)| (k.clone(), v.clone())));
    out
}

fn key(k: &str) -> String {
    format!("{PREFIX}{k}")
}

/// JSON text of a serializable value (serde_json writes floats that read back exactly).
fn json<T: serde::Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "null".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props(extra: &[(&str, &str)]) -> Vec<(String, String)> {
        let mut p = vec![
            (
                "rlshap.feature_names",
                r#"["velocity","prev_acceleration"]"#,
            ),
            ("rlshap.input_min", "[0,-3]"),
            ("rlshap.input_max", "[37,3]"),
            ("rlshap.input_normalized", "true"),
        ];
        p.extend_from_slice(extra);
        p.into_iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
    }

    #[test]
    fn reads_and_writes_back() {
        let p = props(&[
            ("rlshap.feature_units", r#"["m/s","m/s^2"]"#),
            ("rlshap.background_states", "[[1,0.5],[2,-0.5]]"),
            ("producer", "x"),
        ]);
        let m = parse(&p, None, Path::new("a.onnx.json")).unwrap();
        assert_eq!(m.feature_names, ["velocity", "prev_acceleration"]);
        assert_eq!(m.background.as_ref().unwrap().0, [1.0, 0.5, 2.0, -0.5]);
        assert_eq!(m.other["producer"], "x");
        let again = parse(&to_props(&m), None, Path::new("a.onnx.json")).unwrap();
        assert_eq!(again, m);
    }

    #[test]
    fn missing_and_inconsistent_say_what_to_add() {
        let mut p = props(&[]);
        p.retain(|(k, _)| k != "rlshap.input_normalized");
        let e = parse(&p, None, Path::new("a.onnx.json")).unwrap_err();
        assert!(
            e.contains("'rlshap.input_normalized' is missing") && e.contains("a.onnx.json"),
            "{e}"
        );
        let e = parse(
            &props(&[])
                .into_iter()
                .map(|(k, v)| {
                    if k == "rlshap.input_max" {
                        (k, "[37]".into())
                    } else {
                        (k, v)
                    }
                })
                .collect::<Vec<_>>(),
            None,
            Path::new("a"),
        )
        .unwrap_err();
        assert!(e.contains("1/2") || e.contains("2/1"), "{e}");
        let side: serde_json::Map<String, Value> =
            serde_json::from_str(r#"{"input_normalized": false}"#).unwrap();
        let e = parse(&props(&[]), Some(&side), Path::new("a.onnx.json")).unwrap_err();
        assert!(e.contains("disagree"), "{e}");
        let e = parse(
            &props(&[("rlshap.feature_name", "[]")]),
            None,
            Path::new("a"),
        )
        .unwrap_err();
        assert!(
            e.contains("unknown metadata key 'rlshap.feature_name'"),
            "{e}"
        );
    }

    #[test]
    fn sidecar_alone_is_enough() {
        let side: serde_json::Map<String, Value> = serde_json::from_str(
            r#"{"feature_names": ["velocity"], "input_min": [0], "input_max": [37], "input_normalized": false}"#,
        )
        .unwrap();
        let m = parse(&[], Some(&side), Path::new("a.onnx.json")).unwrap();
        assert!(!m.input_normalized);
    }
}
