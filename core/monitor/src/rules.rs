//! The rules file: YAML with a list of rules, each an id, a severity, a condition in the
//! [`crate::expr`] language, a message with placeholders, the features it concerns, and
//! optionally hysteresis and a per-feature expansion.
//!
//! ```yaml
//! version: 1
//! reference: monitor_profile.json      # optional, for ref.<feature>; relative to this file
//! rules:
//!   - id: speeding_velocity_pushes_up
//!     severity: ERROR                   # WARN or ERROR
//!     features: [velocity, current_speed_limit]
//!     rationale: a vehicle that accelerates because it is fast is misbehaving (the paper's example)
//!     when: historically[5](velocity > current_speed_limit + 0.3 and action > 0 and shap.velocity > 0)
//!     message: "{velocity:.1} m/s over the {current_speed_limit:.1} m/s limit; velocity pushes the action up by {shap.velocity:+.2}"
//!     clear: {margin: 0.1, steps: 5}    # hysteresis: clears after 5 evaluations below -0.1
//!   - id: drift
//!     foreach: all                      # one rule per feature: drift.velocity, …; $f is the feature
//!     …
//! ```
//!
//! Every error names the file, line and column and, when it is in a rule, the rule's id.

use crate::eval::{compile_rules, Compiled};
use crate::record::Profile;
use crate::yaml::{self, Node, Pos};
use std::fmt;
use std::path::{Path, PathBuf};

/// Where the shipped rules live in the repository (and the name errors in them carry).
pub const DEFAULT_RULES_FILE: &str = "configs/monitor_rules.yaml";
const DEFAULT_RULES: &str = include_str!("../../../configs/monitor_rules.yaml");
const DEFAULT_PROFILE: &str = include_str!("../../../configs/monitor_profile.json");

/// A rule's severity; its `/diagnostics` level is 1 (WARN) or 2 (ERROR).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub enum Severity {
    #[serde(rename = "WARN")]
    Warn,
    #[serde(rename = "ERROR")]
    Error,
}

impl Severity {
    pub fn name(self) -> &'static str {
        match self {
            Severity::Warn => "WARN",
            Severity::Error => "ERROR",
        }
    }

    /// `diagnostic_msgs/DiagnosticStatus` level.
    pub fn level(self) -> u8 {
        match self {
            Severity::Warn => 1,
            Severity::Error => 2,
        }
    }
}

impl fmt::Display for Severity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An error in a rules file (or in binding its rules to the explanations' features).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct RuleError {
    pub file: String,
    pub line: usize,
    pub col: usize,
    /// The rule's id, when the error is inside a rule.
    pub rule: Option<String>,
    pub message: String,
}

impl fmt::Display for RuleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}: ", self.file, self.line, self.col)?;
        if let Some(r) = &self.rule {
            write!(f, "rule '{r}': ")?;
        }
        f.write_str(&self.message)
    }
}

/// A text from the file with where it starts, to place errors inside it.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    pub text: String,
    pub pos: Pos,
    pub quoted: bool,
}

/// Hysteresis: once fired, a rule clears only after `steps` consecutive evaluations with a
/// robustness below `-margin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clear {
    pub margin: f64,
    pub steps: u32,
}

impl Default for Clear {
    fn default() -> Self {
        Clear {
            margin: 0.0,
            steps: 1,
        }
    }
}

/// Per-feature expansion of a rule.
#[derive(Debug, Clone, PartialEq)]
pub enum Foreach {
    /// Every feature of the explanations.
    All,
    List(Vec<Located>),
}

/// One rule as written.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleDef {
    pub id: String,
    pub pos: Pos,
    pub severity: Severity,
    pub features: Vec<Located>,
    pub rationale: String,
    pub when: Located,
    pub message: Located,
    pub clear: Clear,
    pub foreach: Option<Foreach>,
}

/// A parsed and checked rules file.
#[derive(Debug, Clone)]
pub struct RuleSet {
    pub file: String,
    pub text: String,
    pub rules: Vec<RuleDef>,
    pub reference: Option<Profile>,
}

pub(crate) struct Ctx<'a> {
    pub file: &'a str,
    pub text: &'a str,
}

impl Ctx<'_> {
    pub fn at(&self, pos: Pos, rule: Option<&str>, message: impl Into<String>) -> RuleError {
        RuleError {
            file: self.file.to_string(),
            line: pos.line,
            col: pos.col,
            rule: rule.map(str::to_string),
            message: message.into(),
        }
    }

    /// The file position of byte `offset` in a located text.
    pub fn inside(&self, l: &Located, offset: usize) -> Pos {
        let before = &l.text[..offset.min(l.text.len())];
        let nl = before.matches('\n').count();
        if nl == 0 && !l.text.contains('\n') {
            return Pos {
                line: l.pos.line,
                col: l.pos.col + usize::from(l.quoted) + before.chars().count(),
            };
        }
        // A block or multi-line scalar (folded ones lose their line breaks): find the word at
        // the offset in the file's lines from the scalar's start on.
        let word: String = l.text[offset.min(l.text.len())..]
            .chars()
            .take_while(|c| !c.is_whitespace())
            .collect();
        if !word.is_empty() {
            for (i, fl) in self
                .text
                .lines()
                .enumerate()
                .skip(l.pos.line.saturating_sub(1))
            {
                if let Some(c) = fl.find(word.as_str()) {
                    return Pos {
                        line: i + 1,
                        col: fl[..c].chars().count() + 1,
                    };
                }
            }
        }
        l.pos
    }
}

fn located(n: &Node) -> Option<Located> {
    match n {
        Node::Scalar(s, p, q) => Some(Located {
            text: s.clone(),
            pos: *p,
            quoted: *q,
        }),
        _ => None,
    }
}

fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// The `reference:` profile of a rules file cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct ReferenceError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

impl RuleSet {
    /// Reads and checks a rules file; `known_features` are the feature names rules may use.
    pub fn load(path: &Path, known_features: &[String]) -> Result<RuleSet, RuleError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| RuleError {
            file: file.clone(),
            line: 0,
            col: 0,
            rule: None,
            message: format!("cannot read: {e}"),
        })?;
        RuleSet::parse(&text, &file, path.parent(), known_features)
    }

    /// Parses and checks rules text named `file`; a `reference:` path is resolved against
    /// `dir` (the file's folder).
    pub fn parse(
        text: &str,
        file: &str,
        dir: Option<&Path>,
        known_features: &[String],
    ) -> Result<RuleSet, RuleError> {
        let read = |rel: &str| -> Result<String, ReferenceError> {
            let path: PathBuf = match dir {
                Some(d) => d.join(rel),
                None => PathBuf::from(rel),
            };
            std::fs::read_to_string(&path).map_err(|source| ReferenceError { path, source })
        };
        RuleSet::parse_with(text, file, &read, known_features)
    }

    /// The rules shipped in `configs/monitor_rules.yaml` (embedded, with their reference
    /// profile `configs/monitor_profile.json`).
    pub fn builtin(known_features: &[String]) -> Result<RuleSet, RuleError> {
        let read = |rel: &str| -> Result<String, ReferenceError> {
            if rel == "monitor_profile.json" {
                Ok(DEFAULT_PROFILE.to_string())
            } else {
                Err(ReferenceError {
                    path: PathBuf::from(rel),
                    source: std::io::Error::new(std::io::ErrorKind::NotFound, "not embedded"),
                })
            }
        };
        RuleSet::parse_with(DEFAULT_RULES, DEFAULT_RULES_FILE, &read, known_features)
    }

    /// [`RuleSet::parse`] with `read` resolving the `reference:` path to its text.
    pub fn parse_with(
        text: &str,
        file: &str,
        read: &dyn Fn(&str) -> Result<String, ReferenceError>,
        known_features: &[String],
    ) -> Result<RuleSet, RuleError> {
        let cx = Ctx { file, text };
        let root = yaml::parse(text).map_err(|e| cx.at(e.pos, None, e.message))?;
        let Node::Map(top, p) = &root else {
            return Err(cx.at(root.pos(), None, "a rules file is a mapping with 'rules:'"));
        };
        let mut rules_node = None;
        let mut reference = None;
        for (k, v) in top {
            match k.as_str() {
                Some("version") => {
                    if v.as_str() != Some("1") {
                        return Err(cx.at(
                            v.pos(),
                            None,
                            "unsupported version (this monitor reads version 1)",
                        ));
                    }
                }
                Some("reference") => {
                    let Some(rel) = v.as_str() else {
                        return Err(cx.at(v.pos(), None, "reference: expected a file path"));
                    };
                    let prof = read(rel)
                        .map_err(|e| e.to_string())
                        .and_then(|t| {
                            serde_json::from_str::<Profile>(&t)
                                .map_err(|e| format!("{rel}: not a monitor profile: {e}"))
                        })
                        .map_err(|e| cx.at(v.pos(), None, format!("reference: {e}")))?;
                    if let Some((f, x)) = prof
                        .mean_abs_shap
                        .iter()
                        .find(|(_, x)| !x.is_finite() || **x < 0.0)
                    {
                        return Err(cx.at(
                            v.pos(),
                            None,
                            format!("reference: mean |SHAP| of {f} is {x}"),
                        ));
                    }
                    reference = Some(prof);
                }
                Some("rules") => rules_node = Some(v),
                _ => {
                    return Err(cx.at(
                        k.pos(),
                        None,
                        format!(
                            "unknown key '{}' (version, reference, rules)",
                            k.as_str().unwrap_or("?")
                        ),
                    ))
                }
            }
        }
        let Some(rules_node) = rules_node else {
            return Err(cx.at(*p, None, "missing 'rules:' list"));
        };
        let Node::Seq(items, _) = rules_node else {
            return Err(cx.at(rules_node.pos(), None, "'rules:' must be a list"));
        };
        let mut rules: Vec<RuleDef> = Vec::new();
        for item in items {
            let r = parse_rule(&cx, item)?;
            if rules.iter().any(|o| o.id == r.id) {
                return Err(cx.at(r.pos, Some(&r.id), "duplicate rule id"));
            }
            rules.push(r);
        }
        let set = RuleSet {
            file: file.to_string(),
            text: text.to_string(),
            rules,
            reference,
        };
        // Names, types, operators, placeholders and cycles: compile against the known features.
        set.compile(known_features, true)?;
        Ok(set)
    }

    /// Compiles the rules for explanations with `features` (in their order).
    pub(crate) fn compile(
        &self,
        features: &[String],
        background: bool,
    ) -> Result<Compiled, RuleError> {
        let cx = Ctx {
            file: &self.file,
            text: &self.text,
        };
        compile_rules(&cx, self, features, background)
    }
}

fn parse_rule(cx: &Ctx, item: &Node) -> Result<RuleDef, RuleError> {
    let Node::Map(kv, pos) = item else {
        return Err(cx.at(
            item.pos(),
            None,
            "a rule is a mapping (id, severity, when, message, …)",
        ));
    };
    let id_node = item.get("id");
    let id = match id_node {
        Some(n) => match n.as_str() {
            Some(s) if valid_id(s) => s.to_string(),
            _ => return Err(cx.at(n.pos(), None, "id: letters, digits, '_' or '-'")),
        },
        None => return Err(cx.at(*pos, None, "rule without an 'id'")),
    };
    let rid = Some(id.as_str());
    let scalar = |key: &str| -> Result<Option<Located>, RuleError> {
        match item.get(key) {
            None => Ok(None),
            Some(n) => located(n).map(Some).ok_or_else(|| {
                cx.at(
                    n.pos(),
                    rid,
                    format!("{key}: expected text, found {}", n.kind()),
                )
            }),
        }
    };
    for (k, _) in kv {
        let key = k.as_str().unwrap_or("?");
        if ![
            "id",
            "severity",
            "features",
            "rationale",
            "when",
            "message",
            "clear",
            "foreach",
        ]
        .contains(&key)
        {
            return Err(cx.at(
                k.pos(),
                rid,
                format!("unknown key '{key}' (id, severity, when, message, features, rationale, clear, foreach)"),
            ));
        }
    }
    let severity = match scalar("severity")? {
        None => return Err(cx.at(*pos, rid, "missing 'severity' (WARN or ERROR)")),
        Some(l) => match l.text.as_str() {
            "WARN" | "warn" | "WARNING" => Severity::Warn,
            "ERROR" | "error" => Severity::Error,
            other => return Err(cx.at(l.pos, rid, format!("severity '{other}': WARN or ERROR"))),
        },
    };
    let when = scalar("when")?.ok_or_else(|| cx.at(*pos, rid, "missing 'when' (the condition)"))?;
    let message = scalar("message")?.ok_or_else(|| cx.at(*pos, rid, "missing 'message'"))?;
    let rationale = scalar("rationale")?.map(|l| l.text).unwrap_or_default();
    let list = |key: &str, n: &Node| -> Result<Vec<Located>, RuleError> {
        match n {
            Node::Seq(v, _) => v
                .iter()
                .map(|x| {
                    located(x).ok_or_else(|| {
                        cx.at(x.pos(), rid, format!("{key}: expected feature names"))
                    })
                })
                .collect(),
            _ => Err(cx.at(
                n.pos(),
                rid,
                format!("{key}: expected a list of feature names"),
            )),
        }
    };
    let features = match item.get("features") {
        None => Vec::new(),
        Some(n) => list("features", n)?,
    };
    let foreach = match item.get("foreach") {
        None => None,
        Some(n) if n.as_str() == Some("all") => Some(Foreach::All),
        Some(n) => Some(Foreach::List(list("foreach", n)?)),
    };
    let clear = match item.get("clear") {
        None => Clear::default(),
        Some(n @ Node::Map(ckv, _)) => {
            let mut c = Clear::default();
            for (k, v) in ckv {
                let s = v.as_str().unwrap_or("");
                match k.as_str() {
                    Some("margin") => match s.parse::<f64>() {
                        Ok(m) if m.is_finite() && m >= 0.0 => c.margin = m,
                        _ => return Err(cx.at(v.pos(), rid, "clear.margin: a number ≥ 0")),
                    },
                    Some("steps") => match s.parse::<u32>() {
                        Ok(st) if st >= 1 => c.steps = st,
                        _ => return Err(cx.at(v.pos(), rid, "clear.steps: an integer ≥ 1")),
                    },
                    _ => return Err(cx.at(k.pos(), rid, "clear: margin and steps only")),
                }
            }
            let _ = n;
            c
        }
        Some(n) => return Err(cx.at(n.pos(), rid, "clear: expected {margin: M, steps: N}")),
    };
    Ok(RuleDef {
        id,
        pos: id_node.map_or(*pos, Node::pos),
        severity,
        features,
        rationale,
        when,
        message,
        clear,
        foreach,
    })
}
