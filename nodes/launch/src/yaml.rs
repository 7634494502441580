//! A launch file's YAML as Jazzy's launch_yaml sees it: `yaml.safe_load` of PyYAML, which
//! follows YAML 1.1 — a plain `10` is an int, `10.0` a float, but `1e20` (no dot) and `1.0e20`
//! (no exponent sign) are strings, and `on`/`yes`/`off`/`no` are booleans. launch_yaml checks
//! attribute types without coercion, so the typing decides whether a file is valid; it is
//! reproduced here from PyYAML's implicit resolvers. Every node keeps its line and column.

use regex::Regex;
use saphyr_parser::{Event, Parser, ScalarStyle, Span};
use std::collections::HashMap;
use std::sync::OnceLock;

/// A position in the file, both 1-based.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Pos {
    pub line: usize,
    pub col: usize,
}

impl std::fmt::Display for Pos {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}, column {}", self.line, self.col)
    }
}

/// A YAML value typed as PyYAML's `safe_load` types it.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Str(String),
    Int(String),
    Float(f64),
    Bool(bool),
    Null,
    /// A timestamp or another implicit type launch never accepts where a string is expected.
    Other(&'static str),
    Seq(Vec<Node>),
    Map(Vec<(Node, Node)>),
}

impl Value {
    /// The Python type name, for messages like launch_yaml's.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Str(_) => "str",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Bool(_) => "bool",
            Value::Null => "NoneType",
            Value::Other(t) => t,
            Value::Seq(_) => "list",
            Value::Map(_) => "dict",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub value: Value,
    pub pos: Pos,
    /// For scalars: where its text starts in the file and whether it is written on one line
    /// (then a character offset into it maps to a column).
    pub text_start: Pos,
    pub single_line: bool,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{pos}: {message}")]
pub struct YamlError {
    pub pos: Pos,
    pub message: String,
}

fn pos_of(span: &Span) -> Pos {
    Pos {
        line: span.start.line(),
        col: span.start.col() + 1,
    }
}

fn re(cell: &'static OnceLock<Regex>, pattern: &str) -> &'static Regex {
    cell.get_or_init(|| Regex::new(pattern).unwrap_or_else(|e| panic!("bad built-in regex: {e}")))
}

/// PyYAML's implicit resolvers (yaml/resolver.py), applied to a plain scalar.
pub fn resolve_plain(s: &str) -> Value {
    static BOOL: OnceLock<Regex> = OnceLock::new();
    static FLOAT: OnceLock<Regex> = OnceLock::new();
    static INT: OnceLock<Regex> = OnceLock::new();
    static NULL: OnceLock<Regex> = OnceLock::new();
    static TIMESTAMP: OnceLock<Regex> = OnceLock::new();
    if re(
        &BOOL,
        r"^(?:yes|Yes|YES|no|No|NO|true|True|TRUE|false|False|FALSE|on|On|ON|off|Off|OFF)$",
    )
    .is_match(s)
    {
        return Value::Bool(matches!(
            s.to_ascii_lowercase().as_str(),
            "yes" | "true" | "on"
        ));
    }
    if re(&NULL, r"^(?:~|null|Null|NULL|)$").is_match(s) {
        return Value::Null;
    }
    if re(&INT, r"^(?:[-+]?0b[0-1_]+|[-+]?0[0-7_]+|[-+]?(?:0|[1-9][0-9_]*)|[-+]?0x[0-9a-fA-F_]+|[-+]?[1-9][0-9_]*(?::[0-5]?[0-9])+)$").is_match(s) {
        return Value::Int(s.to_string());
    }
    if re(&FLOAT, r"^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+][0-9]+)?|\.[0-9][0-9_]*(?:[eE][-+][0-9]+)?|[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$").is_match(s) {
        return Value::Float(float_value(s));
    }
    if re(&TIMESTAMP, r"^(?:[0-9][0-9][0-9][0-9]-[0-9][0-9]-[0-9][0-9]|[0-9][0-9][0-9][0-9]-[0-9][0-9]?-[0-9][0-9]?(?:[Tt]|[ \t]+)[0-9][0-9]?:[0-9][0-9]:[0-9][0-9](?:\.[0-9]*)?(?:[ \t]*(?:Z|[-+][0-9][0-9]?(?::[0-9][0-9])?))?)$").is_match(s) {
        return Value::Other("datetime");
    }
    if s == "=" || s == "<<" {
        return Value::Other("special YAML value");
    }
    Value::Str(s.to_string())
}

/// PyYAML's `construct_yaml_float` for a text its resolver typed as float.
fn float_value(s: &str) -> f64 {
    let t: String = s
        .chars()
        .filter(|c| *c != '_')
        .collect::<String>()
        .to_lowercase();
    let (sign, t) = match t.strip_prefix('-') {
        Some(r) => (-1.0, r.to_string()),
        None => (1.0, t.strip_prefix('+').unwrap_or(&t).to_string()),
    };
    if t == ".inf" {
        return sign * f64::INFINITY;
    }
    if t == ".nan" {
        return f64::NAN;
    }
    if t.contains(':') {
        // Sexagesimal: 1:30.5 = 90.5.
        let mut v = 0.0;
        for part in t.split(':') {
            v = v * 60.0 + part.parse::<f64>().unwrap_or(f64::NAN);
        }
        return sign * v;
    }
    sign * t.parse::<f64>().unwrap_or(f64::NAN)
}

/// Parses one YAML document into typed nodes.
pub fn load(text: &str) -> Result<Node, YamlError> {
    let mut parser = Parser::new_from_str(text);
    let mut anchors: HashMap<usize, Node> = HashMap::new();
    let mut docs = Vec::new();
    let err = |pos: Pos, message: String| YamlError { pos, message };
    // A stack of containers being built: (node so far, pending map key).
    enum Frame {
        Seq(Node, usize),
        Map(Node, usize, Option<Node>),
    }
    let mut stack: Vec<Frame> = Vec::new();
    let mut last = Pos::default();
    while let Some(ev) = parser.next_event() {
        let (ev, span) = ev.map_err(|e| {
            err(
                Pos {
                    line: e.marker().line(),
                    col: e.marker().col() + 1,
                },
                format!("not valid YAML: {}", e.info()),
            )
        })?;
        let pos = pos_of(&span);
        last = pos;
        let done: Option<(Node, usize)> = match ev {
            Event::StreamStart | Event::StreamEnd | Event::DocumentStart(_) | Event::Nothing => {
                None
            }
            Event::DocumentEnd => None,
            Event::Alias(id) => Some((
                anchors
                    .get(&id)
                    .cloned()
                    .ok_or_else(|| err(pos, "an alias to an unknown anchor".into()))?,
                0,
            )),
            Event::Scalar(v, style, anchor, tag) => {
                if tag.is_some() {
                    return Err(err(
                        pos,
                        "YAML tags (!!type) are not supported in launch files".into(),
                    ));
                }
                let value = match style {
                    ScalarStyle::Plain => resolve_plain(&v),
                    _ => Value::Str(v.to_string()),
                };
                let quoted = matches!(style, ScalarStyle::SingleQuoted | ScalarStyle::DoubleQuoted);
                let text_start = if quoted {
                    Pos {
                        line: pos.line,
                        col: pos.col + 1,
                    }
                } else {
                    pos
                };
                Some((
                    Node {
                        value,
                        pos,
                        text_start,
                        single_line: span.start.line() == span.end.line()
                            && matches!(
                                style,
                                ScalarStyle::Plain
                                    | ScalarStyle::SingleQuoted
                                    | ScalarStyle::DoubleQuoted
                            ),
                    },
                    anchor,
                ))
            }
            Event::SequenceStart(anchor, tag) | Event::MappingStart(anchor, tag)
                if tag.is_some() =>
            {
                let _ = anchor;
                return Err(err(
                    pos,
                    "YAML tags (!!type) are not supported in launch files".into(),
                ));
            }
            Event::SequenceStart(anchor, _) => {
                stack.push(Frame::Seq(node(Value::Seq(Vec::new()), pos), anchor));
                None
            }
            Event::MappingStart(anchor, _) => {
                stack.push(Frame::Map(node(Value::Map(Vec::new()), pos), anchor, None));
                None
            }
            Event::SequenceEnd | Event::MappingEnd => match stack.pop() {
                Some(Frame::Seq(n, a)) | Some(Frame::Map(n, a, None)) => Some((n, a)),
                Some(Frame::Map(n, _, Some(_))) => {
                    return Err(err(n.pos, "a mapping key without a value".into()))
                }
                None => return Err(err(pos, "unbalanced YAML".into())),
            },
        };
        let Some((n, anchor)) = done else { continue };
        if anchor != 0 {
            anchors.insert(anchor, n.clone());
        }
        match stack.last_mut() {
            None => docs.push(n),
            Some(Frame::Seq(s, _)) => {
                if let Value::Seq(items) = &mut s.value {
                    items.push(n);
                }
            }
            Some(Frame::Map(m, _, key)) => match key.take() {
                None => *key = Some(n),
                Some(k) => {
                    if let Value::Map(entries) = &mut m.value {
                        entries.push((k, n));
                    }
                }
            },
        }
    }
    match docs.len() {
        1 => docs.pop().ok_or_else(|| err(last, "empty".into())),
        0 => Err(err(last, "the file holds no YAML document".into())),
        _ => Err(err(docs[1].pos, "expected a single YAML document".into())),
    }
}

fn node(value: Value, pos: Pos) -> Node {
    Node {
        value,
        pos,
        text_start: pos,
        single_line: false,
    }
}

impl Node {
    /// Looks a key up in a mapping (PyYAML keeps the last of duplicate keys).
    pub fn get(&self, key: &str) -> Option<&Node> {
        match &self.value {
            Value::Map(entries) => entries
                .iter()
                .rev()
                .find(|(k, _)| matches!(&k.value, Value::Str(s) if s == key))
                .map(|(_, v)| v),
            _ => None,
        }
    }

    /// The position of character `offset` of this scalar's text, when it can be told.
    pub fn pos_at(&self, offset: usize) -> Pos {
        if self.single_line {
            Pos {
                line: self.text_start.line,
                col: self.text_start.col + offset,
            }
        } else {
            self.text_start
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_scalars_are_typed_as_pyyaml_types_them() {
        for (s, t) in [
            ("10", "int"),
            ("10.0", "float"),
            ("1e20", "str"),
            ("1.0e20", "str"),
            ("1.0e+20", "float"),
            ("on", "bool"),
            ("y", "str"),
            ("~", "NoneType"),
            (".inf", "float"),
            ("1:30", "int"),
            ("2024-01-01", "datetime"),
            ("lockstep", "str"),
            ("0x1F", "int"),
        ] {
            assert_eq!(resolve_plain(s).type_name(), t, "{s}");
        }
        assert_eq!(resolve_plain("1.5e+2"), Value::Float(150.0));
        assert_eq!(resolve_plain("1:30.5"), Value::Float(90.5));
        assert_eq!(resolve_plain("-.inf"), Value::Float(f64::NEG_INFINITY));
    }

    #[test]
    fn nodes_keep_positions_and_quoting() {
        let n = load("launch:\n  - a: \"10\"\n    b: 10\n    c: 'x y'\n").unwrap();
        let l = n.get("launch").unwrap();
        let Value::Seq(items) = &l.value else {
            panic!()
        };
        let e = &items[0];
        assert_eq!(e.get("a").unwrap().value, Value::Str("10".into()));
        assert_eq!(e.get("b").unwrap().value, Value::Int("10".into()));
        let c = e.get("c").unwrap();
        assert_eq!(c.pos, Pos { line: 4, col: 8 });
        assert_eq!(c.pos_at(2), Pos { line: 4, col: 11 });
        assert!(load("a: [1,").is_err());
        assert!(load("").is_err());
        assert_eq!(
            load("a: &x 1\nb: *x\n").unwrap().get("b").unwrap().value,
            Value::Int("1".into())
        );
    }
}
