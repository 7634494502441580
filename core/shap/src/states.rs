//! Reading states and background rows from CSV.
//!
//! Two layouts are accepted:
//! * **features**: one column per model input, named by the input's name or an alias, in any
//!   order, plus an optional `weight` column; any other column is an error.
//! * **rollout**: the simulator's trajectory CSV, recognized by its `obs_raw_*` columns; input
//!   `f` is read from `obs_raw_<f or alias>` and every other column is ignored.
//!
//! Values are raw (physical units); NaN, ±inf, empty or unparsable fields, and rows whose field
//! count differs from the header are errors naming the line and column.

use thiserror::Error;

/// The names a model input may have in a CSV header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FeatureColumn {
    pub name: String,
    pub aliases: Vec<String>,
}

impl FeatureColumn {
    pub fn new(name: impl Into<String>) -> Self {
        FeatureColumn {
            name: name.into(),
            aliases: Vec::new(),
        }
    }

    pub fn with_alias(mut self, alias: impl Into<String>) -> Self {
        let a = alias.into();
        if a != self.name && !self.aliases.contains(&a) {
            self.aliases.push(a);
        }
        self
    }

    fn names(&self) -> impl Iterator<Item = &str> {
        std::iter::once(self.name.as_str()).chain(self.aliases.iter().map(String::as_str))
    }
}

/// Which layout a file had.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatesFormat {
    Features,
    Rollout,
}

/// Rows read from a CSV, in the order of the requested features.
#[derive(Debug, Clone, PartialEq)]
pub struct StatesTable {
    pub n_features: usize,
    /// Row-major `[N, n_features]`, raw values.
    pub rows: Vec<f64>,
    /// From the `weight` column (features layout only).
    pub weights: Option<Vec<f64>>,
    pub format: StatesFormat,
}

impl StatesTable {
    pub fn len(&self) -> usize {
        self.rows.len() / self.n_features.max(1)
    }
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    pub fn row(&self, i: usize) -> &[f64] {
        &self.rows[i * self.n_features..(i + 1) * self.n_features]
    }
}

/// The name of the optional weight column.
pub const WEIGHT_COLUMN: &str = "weight";
/// Prefix of the raw observation columns of a rollout CSV.
pub const ROLLOUT_PREFIX: &str = "obs_raw_";

#[derive(Debug, Error, Clone, PartialEq)]
pub enum StatesError {
    #[error("the file is empty (no header line)")]
    NoHeader,
    #[error("no data rows after the header")]
    NoRows,
    #[error("unknown column '{column}' (expected the model's inputs: {expected}, and optionally 'weight')")]
    UnknownColumn { column: String, expected: String },
    #[error("column '{column}' appears twice (as '{first}' and '{second}')")]
    DuplicateColumn {
        column: String,
        first: String,
        second: String,
    },
    #[error("no column for model input '{feature}' (looked for {looked_for})")]
    MissingColumn { feature: String, looked_for: String },
    #[error("line {line}: {got} fields, the header has {want}")]
    FieldCount {
        line: usize,
        got: usize,
        want: usize,
    },
    #[error("line {line}, column '{column}': '{text}' is not a number")]
    BadNumber {
        line: usize,
        column: String,
        text: String,
    },
    #[error("line {line}, column '{column}': {value} is not finite")]
    NonFinite {
        line: usize,
        column: String,
        value: f64,
    },
    #[error("line {line}, column '{column}': {value:e} cannot be represented in f32, the actor's precision (|x| ≤ 3.4e38)")]
    NotRepresentable {
        line: usize,
        column: String,
        value: f64,
    },
    #[error("line {line}: weight {value} must be finite and ≥ 0")]
    BadWeight { line: usize, value: f64 },
}

/// Parses a states CSV for the model inputs `features` (see the module docs).
pub fn parse_states_csv(
    text: &str,
    features: &[FeatureColumn],
) -> Result<StatesTable, StatesError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines.next().ok_or(StatesError::NoHeader)?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let rollout = cols.iter().any(|c| c.starts_with(ROLLOUT_PREFIX));
    // Column index of each feature, and of the weight.
    let mut index: Vec<Option<usize>> = vec![None; features.len()];
    let mut weight_col = None;
    if rollout {
        for (f, slot) in features.iter().zip(index.iter_mut()) {
            *slot = f.names().find_map(|n| {
                cols.iter()
                    .position(|c| *c == format!("{ROLLOUT_PREFIX}{n}"))
            });
            if slot.is_none() {
                return Err(StatesError::MissingColumn {
                    feature: f.name.clone(),
                    looked_for: f
                        .names()
                        .map(|n| format!("'{ROLLOUT_PREFIX}{n}'"))
                        .collect::<Vec<_>>()
                        .join(" or "),
                });
            }
        }
    } else {
        for (ci, c) in cols.iter().enumerate() {
            if *c == WEIGHT_COLUMN {
                if weight_col.is_some() {
                    return Err(StatesError::DuplicateColumn {
                        column: WEIGHT_COLUMN.into(),
                        first: WEIGHT_COLUMN.into(),
                        second: WEIGHT_COLUMN.into(),
                    });
                }
                weight_col = Some(ci);
                continue;
            }
            let Some(fi) = features.iter().position(|f| f.names().any(|n| n == *c)) else {
                return Err(StatesError::UnknownColumn {
                    column: c.to_string(),
                    expected: features
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                });
            };
            if let Some(prev) = index[fi] {
                return Err(StatesError::DuplicateColumn {
                    column: features[fi].name.clone(),
                    first: cols[prev].to_string(),
                    second: c.to_string(),
                });
            }
            index[fi] = Some(ci);
        }
        if let Some(fi) = index.iter().position(Option::is_none) {
            return Err(StatesError::MissingColumn {
                feature: features[fi].name.clone(),
                looked_for: features[fi]
                    .names()
                    .map(|n| format!("'{n}'"))
                    .collect::<Vec<_>>()
                    .join(" or "),
            });
        }
    }
    let index: Vec<usize> = index.into_iter().flatten().collect();
    let mut rows = Vec::new();
    let mut weights = weight_col.map(|_| Vec::new());
    for (line, l) in lines {
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(StatesError::FieldCount {
                line,
                got: fields.len(),
                want: cols.len(),
            });
        }
        let number = |ci: usize| -> Result<f64, StatesError> {
            let t = fields[ci];
            let v: f64 = t.parse().map_err(|_| StatesError::BadNumber {
                line,
                column: cols[ci].to_string(),
                text: t.to_string(),
            })?;
            if !v.is_finite() {
                return Err(StatesError::NonFinite {
                    line,
                    column: cols[ci].to_string(),
                    value: v,
                });
            }
            Ok(v)
        };
        for &ci in &index {
            let v = number(ci)?;
            // The actor computes in f32: a value beyond its range would become ±inf there.
            if v.abs() > f64::from(f32::MAX) {
                return Err(StatesError::NotRepresentable {
                    line,
                    column: cols[ci].to_string(),
                    value: v,
                });
            }
            rows.push(v);
        }
        if let (Some(ci), Some(w)) = (weight_col, weights.as_mut()) {
            let v = number(ci).map_err(|e| match e {
                StatesError::NonFinite { line, value, .. } => {
                    StatesError::BadWeight { line, value }
                }
                other => other,
            })?;
            if v < 0.0 {
                return Err(StatesError::BadWeight { line, value: v });
            }
            w.push(v);
        }
    }
    if rows.is_empty() && !features.is_empty() {
        return Err(StatesError::NoRows);
    }
    Ok(StatesTable {
        n_features: features.len(),
        rows,
        weights,
        format: if rollout {
            StatesFormat::Rollout
        } else {
            StatesFormat::Features
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feats() -> Vec<FeatureColumn> {
        vec![
            FeatureColumn::new("velocity"),
            FeatureColumn::new("current_speed_limit").with_alias("current_limit"),
        ]
    }

    #[test]
    fn reads_features_in_any_order_with_weights() {
        let t = parse_states_csv(
            "current_limit,weight,velocity\n# comment\n13.9,1,2.5\n\n33.3,3,4\n",
            &feats(),
        )
        .expect("valid");
        assert_eq!(t.format, StatesFormat::Features);
        assert_eq!(t.rows, vec![2.5, 13.9, 4.0, 33.3]);
        assert_eq!(t.weights, Some(vec![1.0, 3.0]));
        assert_eq!(t.row(1), &[4.0, 33.3]);
    }

    #[test]
    fn reads_rollout_columns_and_ignores_the_rest() {
        let t = parse_states_csv(
            "step,action,obs_raw_velocity,obs_raw_current_limit,obs_velocity\n0,,1.5,13.8,0.04\n1,0.5,2,13.8,\n",
            &feats(),
        )
        .expect("valid");
        assert_eq!(t.format, StatesFormat::Rollout);
        assert_eq!(t.rows, vec![1.5, 13.8, 2.0, 13.8]);
        assert_eq!(t.weights, None);
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let f = feats();
        assert_eq!(parse_states_csv("", &f), Err(StatesError::NoHeader));
        assert_eq!(
            parse_states_csv("velocity,current_limit\n", &f),
            Err(StatesError::NoRows)
        );
        assert!(matches!(
            parse_states_csv("velocity,current_limit,speed\n1,2,3\n", &f),
            Err(StatesError::UnknownColumn { column, .. }) if column == "speed"
        ));
        assert!(matches!(
            parse_states_csv("velocity\n1\n", &f),
            Err(StatesError::MissingColumn { feature, .. }) if feature == "current_speed_limit"
        ));
        assert!(matches!(
            parse_states_csv("velocity,current_limit,current_speed_limit\n1,2,3\n", &f),
            Err(StatesError::DuplicateColumn { .. })
        ));
        assert_eq!(
            parse_states_csv("velocity,current_limit\n1,2\n3\n", &f),
            Err(StatesError::FieldCount {
                line: 3,
                got: 1,
                want: 2
            })
        );
        assert!(matches!(
            parse_states_csv("velocity,current_limit\n1,NaN\n", &f),
            Err(StatesError::NonFinite { line: 2, .. })
        ));
        assert!(matches!(
            parse_states_csv("velocity,current_limit\n1,inf\n", &f),
            Err(StatesError::NonFinite { line: 2, .. })
        ));
        assert!(matches!(
            parse_states_csv("velocity,current_limit\n1,abc\n", &f),
            Err(StatesError::BadNumber { line: 2, .. })
        ));
        assert!(matches!(
            parse_states_csv("velocity,current_limit,weight\n1,2,-1\n", &f),
            Err(StatesError::BadWeight { line: 2, .. })
        ));
        assert!(matches!(
            parse_states_csv("obs_raw_velocity,obs_raw_x\n1,2\n", &f),
            Err(StatesError::MissingColumn { .. })
        ));
        assert!(matches!(
            parse_states_csv("obs_raw_velocity,obs_raw_current_limit\n1,\n", &f),
            Err(StatesError::BadNumber { line: 2, .. })
        ));
        assert!(matches!(
            parse_states_csv("velocity,current_limit\n1e39,13.9\n", &f),
            Err(StatesError::NotRepresentable { line: 2, .. })
        ));
    }
}
