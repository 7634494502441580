//! The condition language: a small expression grammar with past-time temporal operators.
//!
//! ```text
//! expr    := or ( "implies" or )?
//! or      := and ( ("or" | "||") and )*
//! and     := not ( ("and" | "&&") not )*
//! not     := ("not" | "!") not | cmp
//! cmp     := sum ( ("<" | "<=" | ">" | ">=" | "==" | "!=") sum )?
//! sum     := prod ( ("+" | "-") prod )*
//! prod    := unary ( ("*" | "/") unary )*
//! unary   := "-" unary | atom
//! atom    := NUMBER | NAME | NAME "(" args ")" | NAME "[" params "]" "(" args ")" | "(" expr ")"
//! params  := duration ( "," duration )*       duration := NUMBER ( "s" | "ms" )?
//! ```
//!
//! A bare number in brackets counts evaluations (steps), `2s` / `500ms` is simulation time.
//! Names are signals (`velocity`, `shap.velocity`, `action`, …, see [`crate::record`]) or
//! `rule.<id>` (another rule's condition). This module only parses; [`crate::compile`] checks
//! names and types.

use std::fmt;

/// Byte range in the expression text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Span {
    pub start: usize,
    pub end: usize,
}

/// A window or count parameter of a temporal operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Param {
    /// A count of evaluations (also `k` of `atleast`).
    Steps(f64),
    /// Simulation time in seconds.
    Secs(f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
    And,
    Or,
    Implies,
}

impl fmt::Display for BinOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Lt => "<",
            BinOp::Le => "<=",
            BinOp::Gt => ">",
            BinOp::Ge => ">=",
            BinOp::Eq => "==",
            BinOp::Ne => "!=",
            BinOp::And => "and",
            BinOp::Or => "or",
            BinOp::Implies => "implies",
        })
    }
}

/// The parsed expression.
#[derive(Debug, Clone, PartialEq)]
pub enum Ast {
    Num(f64, Span),
    Name(String, Span),
    Neg(Box<Ast>, Span),
    Not(Box<Ast>, Span),
    Bin(BinOp, Box<Ast>, Box<Ast>, Span),
    /// `name[params](args)`; `params` is `None` without brackets.
    Call {
        name: String,
        params: Option<Vec<Param>>,
        args: Vec<Ast>,
        span: Span,
    },
}

impl Ast {
    pub fn span(&self) -> Span {
        match self {
            Ast::Num(_, s) | Ast::Name(_, s) | Ast::Neg(_, s) | Ast::Not(_, s) => *s,
            Ast::Bin(_, _, _, s) => *s,
            Ast::Call { span, .. } => *span,
        }
    }

    /// Every name the expression mentions, with its span (depth first).
    pub fn names(&self, out: &mut Vec<(String, Span)>) {
        match self {
            Ast::Num(..) => {}
            Ast::Name(n, s) => out.push((n.clone(), *s)),
            Ast::Neg(a, _) | Ast::Not(a, _) => a.names(out),
            Ast::Bin(_, a, b, _) => {
                a.names(out);
                b.names(out);
            }
            Ast::Call { args, .. } => args.iter().for_each(|a| a.names(out)),
        }
    }
}

/// A parse error at a byte offset of the expression.
#[derive(Debug, Clone, PartialEq)]
pub struct ExprError {
    pub at: usize,
    pub message: String,
}

fn err<T>(at: usize, message: impl Into<String>) -> Result<T, ExprError> {
    Err(ExprError {
        at,
        message: message.into(),
    })
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Op(&'static str),
    End,
}

fn lex(src: &str) -> Result<Vec<(Tok, Span)>, ExprError> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        let start = i;
        if c.is_ascii_digit() || (c == b'.' && b.get(i + 1).is_some_and(|d| d.is_ascii_digit())) {
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                i += 1;
            }
            // Exponent: 1e-3, 2.5E+4.
            if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                let mut j = i + 1;
                if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
                    j += 1;
                }
                if j < b.len() && b[j].is_ascii_digit() {
                    i = j;
                    while i < b.len() && b[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let text = &src[start..i];
            let v: f64 = match text.parse() {
                Ok(v) => v,
                Err(_) => return err(start, format!("bad number '{text}'")),
            };
            out.push((Tok::Num(v), Span { start, end: i }));
            continue;
        }
        if c.is_ascii_alphabetic() || c == b'_' || c == b'$' {
            while i < b.len()
                && (b[i].is_ascii_alphanumeric() || b[i] == b'_' || b[i] == b'.' || b[i] == b'$')
            {
                i += 1;
            }
            out.push((Tok::Name(src[start..i].to_string()), Span { start, end: i }));
            continue;
        }
        const OPS: [&str; 18] = [
            "<=", ">=", "==", "!=", "&&", "||", "<", ">", "!", "+", "-", "*", "/", "(", ")", "[",
            "]", ",",
        ];
        match OPS.iter().find(|op| src[i..].starts_with(**op)) {
            Some(op) => {
                i += op.len();
                out.push((Tok::Op(op), Span { start, end: i }));
            }
            None => {
                let ch = src[i..].chars().next().unwrap_or('?');
                return err(i, format!("unexpected character '{ch}'"));
            }
        }
    }
    out.push((
        Tok::End,
        Span {
            start: src.len(),
            end: src.len(),
        },
    ));
    Ok(out)
}

struct P {
    toks: Vec<(Tok, Span)>,
    i: usize,
}

fn join(a: Span, b: Span) -> Span {
    Span {
        start: a.start.min(b.start),
        end: a.end.max(b.end),
    }
}

impl P {
    fn peek(&self) -> &Tok {
        &self.toks[self.i.min(self.toks.len() - 1)].0
    }
    fn span(&self) -> Span {
        self.toks[self.i.min(self.toks.len() - 1)].1
    }
    fn bump(&mut self) -> (Tok, Span) {
        let t = self.toks[self.i.min(self.toks.len() - 1)].clone();
        self.i += 1;
        t
    }
    fn is_op(&self, op: &str) -> bool {
        matches!(self.peek(), Tok::Op(o) if *o == op)
    }
    fn is_kw(&self, kw: &str) -> bool {
        matches!(self.peek(), Tok::Name(n) if n == kw)
    }
    fn expect(&mut self, op: &str) -> Result<Span, ExprError> {
        if self.is_op(op) {
            Ok(self.bump().1)
        } else {
            err(self.span().start, format!("expected '{op}' here"))
        }
    }

    fn expr(&mut self) -> Result<Ast, ExprError> {
        let a = self.or()?;
        if self.is_kw("implies") {
            self.bump();
            let b = self.or()?;
            let s = join(a.span(), b.span());
            return Ok(Ast::Bin(BinOp::Implies, Box::new(a), Box::new(b), s));
        }
        Ok(a)
    }
    fn or(&mut self) -> Result<Ast, ExprError> {
        let mut a = self.and()?;
        while self.is_kw("or") || self.is_op("||") {
            self.bump();
            let b = self.and()?;
            let s = join(a.span(), b.span());
            a = Ast::Bin(BinOp::Or, Box::new(a), Box::new(b), s);
        }
        Ok(a)
    }
    fn and(&mut self) -> Result<Ast, ExprError> {
        let mut a = self.not()?;
        while self.is_kw("and") || self.is_op("&&") {
            self.bump();
            let b = self.not()?;
            let s = join(a.span(), b.span());
            a = Ast::Bin(BinOp::And, Box::new(a), Box::new(b), s);
        }
        Ok(a)
    }
    fn not(&mut self) -> Result<Ast, ExprError> {
        if self.is_kw("not") || self.is_op("!") {
            let s = self.bump().1;
            let a = self.not()?;
            let sp = join(s, a.span());
            return Ok(Ast::Not(Box::new(a), sp));
        }
        self.cmp()
    }
    fn cmp(&mut self) -> Result<Ast, ExprError> {
        let a = self.sum()?;
        let op = match self.peek() {
            Tok::Op("<") => BinOp::Lt,
            Tok::Op("<=") => BinOp::Le,
            Tok::Op(">") => BinOp::Gt,
            Tok::Op(">=") => BinOp::Ge,
            Tok::Op("==") => BinOp::Eq,
            Tok::Op("!=") => BinOp::Ne,
            _ => return Ok(a),
        };
        self.bump();
        let b = self.sum()?;
        if matches!(self.peek(), Tok::Op("<" | "<=" | ">" | ">=" | "==" | "!=")) {
            return err(
                self.span().start,
                "comparisons do not chain: write 'a < b and b < c'",
            );
        }
        let s = join(a.span(), b.span());
        Ok(Ast::Bin(op, Box::new(a), Box::new(b), s))
    }
    fn sum(&mut self) -> Result<Ast, ExprError> {
        let mut a = self.prod()?;
        loop {
            let op = match self.peek() {
                Tok::Op("+") => BinOp::Add,
                Tok::Op("-") => BinOp::Sub,
                _ => return Ok(a),
            };
            self.bump();
            let b = self.prod()?;
            let s = join(a.span(), b.span());
            a = Ast::Bin(op, Box::new(a), Box::new(b), s);
        }
    }
    fn prod(&mut self) -> Result<Ast, ExprError> {
        let mut a = self.unary()?;
        loop {
            let op = match self.peek() {
                Tok::Op("*") => BinOp::Mul,
                Tok::Op("/") => BinOp::Div,
                _ => return Ok(a),
            };
            self.bump();
            let b = self.unary()?;
            let s = join(a.span(), b.span());
            a = Ast::Bin(op, Box::new(a), Box::new(b), s);
        }
    }
    fn unary(&mut self) -> Result<Ast, ExprError> {
        if self.is_op("-") {
            let s = self.bump().1;
            let a = self.unary()?;
            let sp = join(s, a.span());
            return Ok(Ast::Neg(Box::new(a), sp));
        }
        self.atom()
    }
    fn param(&mut self) -> Result<Param, ExprError> {
        let (t, s) = self.bump();
        let Tok::Num(v) = t else {
            return err(
                s.start,
                "expected a number of steps or a duration such as 2s",
            );
        };
        // The unit is written right after the number: `2s`, `500ms`.
        if let Tok::Name(u) = self.peek().clone() {
            if self.span().start == s.end {
                self.bump();
                return match u.as_str() {
                    "s" => Ok(Param::Secs(v)),
                    "ms" => Ok(Param::Secs(v * 1e-3)),
                    _ => err(s.end, format!("unknown unit '{u}' (s or ms)")),
                };
            }
        }
        Ok(Param::Steps(v))
    }
    fn atom(&mut self) -> Result<Ast, ExprError> {
        let (t, s) = self.bump();
        match t {
            Tok::Num(v) => Ok(Ast::Num(v, s)),
            Tok::Op("(") => {
                let a = self.expr()?;
                self.expect(")")?;
                Ok(a)
            }
            Tok::Name(n) => {
                if ["and", "or", "not", "implies"].contains(&n.as_str()) {
                    return err(s.start, format!("'{n}' needs an operand before it"));
                }
                let params = if self.is_op("[") {
                    self.bump();
                    let mut ps = vec![self.param()?];
                    while self.is_op(",") {
                        self.bump();
                        ps.push(self.param()?);
                    }
                    self.expect("]")?;
                    if !self.is_op("(") {
                        return err(self.span().start, format!("expected '(' after {n}[…]"));
                    }
                    Some(ps)
                } else {
                    None
                };
                if !self.is_op("(") {
                    return Ok(Ast::Name(n, s));
                }
                self.bump();
                let mut args = Vec::new();
                if !self.is_op(")") {
                    args.push(self.expr()?);
                    while self.is_op(",") {
                        self.bump();
                        args.push(self.expr()?);
                    }
                }
                let end = self.expect(")")?;
                Ok(Ast::Call {
                    name: n,
                    params,
                    args,
                    span: join(s, end),
                })
            }
            Tok::End => err(s.start, "the expression ends too early"),
            Tok::Op(o) => err(s.start, format!("unexpected '{o}'")),
        }
    }
}

/// Parses an expression.
pub fn parse(src: &str) -> Result<Ast, ExprError> {
    let mut p = P {
        toks: lex(src)?,
        i: 0,
    };
    let a = p.expr()?;
    if !matches!(p.peek(), Tok::End) {
        return err(p.span().start, "unexpected text after the expression");
    }
    Ok(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precedence_and_temporal_calls() {
        let a =
            parse("historically[5](velocity > limit + 0.5 and action > 0) or x <= -1e-3").unwrap();
        let Ast::Bin(BinOp::Or, l, r, _) = a else {
            panic!("{a:?}")
        };
        let Ast::Call {
            name, params, args, ..
        } = *l
        else {
            panic!()
        };
        assert_eq!(name, "historically");
        assert_eq!(params, Some(vec![Param::Steps(5.0)]));
        assert!(matches!(&args[0], Ast::Bin(BinOp::And, ..)));
        let Ast::Bin(BinOp::Le, _, rhs, _) = *r else {
            panic!()
        };
        assert!(matches!(*rhs, Ast::Neg(..)));
        let b = parse("atleast[3, 2s](top_flip)").unwrap();
        let Ast::Call { params, .. } = b else {
            panic!()
        };
        assert_eq!(params, Some(vec![Param::Steps(3.0), Param::Secs(2.0)]));
        let c = parse("once[500ms](a > 1)").unwrap();
        let Ast::Call { params, .. } = c else {
            panic!()
        };
        assert_eq!(params, Some(vec![Param::Secs(0.5)]));
    }

    #[test]
    fn errors_have_offsets() {
        assert_eq!(parse("a > ").unwrap_err().at, 4);
        assert_eq!(parse("a >> b").unwrap_err().at, 3);
        assert_eq!(parse("a < b < c").unwrap_err().at, 6);
        assert_eq!(parse("once[2x](a)").unwrap_err().at, 6);
        assert_eq!(parse("a # b").unwrap_err().at, 2);
        assert!(parse("(a > 1").is_err());
    }
}
