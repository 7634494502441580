//! A YAML tree whose every node knows its line and column, built from yaml-rust2's event
//! parser (serde_yaml keeps no positions), so that rule errors can point into the file.

use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::{Marker, TScalarStyle};

/// 1-based line and column in the rules file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Pos {
    pub line: usize,
    pub col: usize,
}

/// A YAML node with its position.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A scalar: text, position of its first character, and whether it was quoted (quoted
    /// scalars start one column after the position of their quote).
    Scalar(String, Pos, bool),
    Seq(Vec<Node>, Pos),
    /// Key/value pairs in file order.
    Map(Vec<(Node, Node)>, Pos),
}

impl Node {
    pub fn pos(&self) -> Pos {
        match self {
            Node::Scalar(_, p, _) | Node::Seq(_, p) | Node::Map(_, p) => *p,
        }
    }

    /// The scalar's text, if it is one.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Node::Scalar(s, _, _) => Some(s),
            _ => None,
        }
    }

    /// The value of `key` in a mapping.
    pub fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(kv, _) => kv
                .iter()
                .find(|(k, _)| k.as_str() == Some(key))
                .map(|(_, v)| v),
            _ => None,
        }
    }

    /// What kind of node this is, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Node::Scalar(..) => "a scalar",
            Node::Seq(..) => "a list",
            Node::Map(..) => "a mapping",
        }
    }
}

/// A YAML syntax error with its position.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntaxError {
    pub pos: Pos,
    pub message: String,
}

#[derive(Default)]
struct Builder {
    stack: Vec<Frame>,
    docs: Vec<Node>,
    error: Option<SyntaxError>,
}

enum Frame {
    Seq(Vec<Node>, Pos),
    Map(Vec<(Node, Node)>, Option<Node>, Pos),
}

fn pos(m: Marker) -> Pos {
    // yaml-rust2: lines are 1-based, columns 0-based.
    Pos {
        line: m.line(),
        col: m.col() + 1,
    }
}

impl Builder {
    fn push(&mut self, n: Node) {
        match self.stack.last_mut() {
            None => self.docs.push(n),
            Some(Frame::Seq(v, _)) => v.push(n),
            Some(Frame::Map(kv, key, _)) => match key.take() {
                None => *key = Some(n),
                Some(k) => kv.push((k, n)),
            },
        }
    }
}

impl MarkedEventReceiver for Builder {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        match ev {
            Event::Scalar(s, style, _, _) => {
                let quoted = matches!(
                    style,
                    TScalarStyle::SingleQuoted | TScalarStyle::DoubleQuoted
                );
                self.push(Node::Scalar(s, pos(mark), quoted));
            }
            Event::SequenceStart(..) => self.stack.push(Frame::Seq(Vec::new(), pos(mark))),
            Event::MappingStart(..) => self.stack.push(Frame::Map(Vec::new(), None, pos(mark))),
            Event::SequenceEnd | Event::MappingEnd => {
                let n = match self.stack.pop() {
                    Some(Frame::Seq(v, p)) => Node::Seq(v, p),
                    Some(Frame::Map(kv, _, p)) => Node::Map(kv, p),
                    None => return,
                };
                self.push(n);
            }
            Event::Alias(_) if self.error.is_none() => {
                self.error = Some(SyntaxError {
                    pos: pos(mark),
                    message: "YAML aliases are not supported in rules files".into(),
                });
            }
            _ => {}
        }
    }
}

/// Parses one YAML document (an empty file gives an empty mapping).
pub fn parse(text: &str) -> Result<Node, SyntaxError> {
    let mut b = Builder::default();
    let mut p = Parser::new_from_str(text);
    p.load(&mut b, false).map_err(|e| SyntaxError {
        pos: pos(*e.marker()),
        message: e.info().to_string(),
    })?;
    if let Some(e) = b.error {
        return Err(e);
    }
    Ok(b.docs
        .into_iter()
        .next()
        .unwrap_or(Node::Map(Vec::new(), Pos { line: 1, col: 1 })))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_of_nested_nodes() {
        let t = "rules:\n  - id: a\n    when: 'x > 1'\n";
        let n = parse(t).unwrap();
        let rules = n.get("rules").unwrap();
        let Node::Seq(items, _) = rules else { panic!() };
        let id = items[0].get("id").unwrap();
        assert_eq!(id.pos(), Pos { line: 2, col: 9 });
        let Node::Scalar(w, p, quoted) = items[0].get("when").unwrap() else {
            panic!()
        };
        assert_eq!(
            (w.as_str(), *p, *quoted),
            ("x > 1", Pos { line: 3, col: 11 }, true)
        );
    }

    #[test]
    fn syntax_error_has_a_position() {
        let e = parse("rules:\n  - id: a\n   bad: [\n").unwrap_err();
        assert!(e.pos.line >= 2, "{e:?}");
    }
}
