//! Substitutions and command lines as Jazzy's launch frontend reads them.
//!
//! - [`parse_template`] follows launch's grammar (`launch/frontend/grammar.lark`): text, and
//!   `$(name arg arg)` with arguments separated by single spaces, quoted with `'…'`/`"…"`, nested
//!   substitutions allowed; `\$(` is a literal `$(`; every text piece then has its backslash
//!   escapes removed (`\x` → `x`), as `replace_escaped_characters` does.
//! - [`split_cmdline`] is `ExecuteProcess._parse_cmdline`: each text piece *between*
//!   substitutions is split with POSIX shlex on its own (so a quote cannot span a
//!   substitution), and a substitution glued to text without whitespace stays in the same
//!   argument. An empty `$(var x)` standing alone is one empty argument.
//!
//! Supported substitutions: `var NAME [DEFAULT]`, `env NAME [DEFAULT]` (Jazzy has no `optenv`).

use std::collections::BTreeMap;

/// A piece of a template: literal text or a substitution.
#[derive(Debug, Clone, PartialEq)]
pub enum Frag {
    /// Text (escapes already removed) and the character offset where it starts.
    Text(String, usize),
    Sub(Subst),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Subst {
    pub kind: SubstKind,
    pub args: Vec<Vec<Frag>>,
    /// Character offset of the `$`.
    pub at: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubstKind {
    Var,
    Env,
}

/// A syntax problem at a character offset of the parsed string.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntaxError {
    pub offset: usize,
    pub message: String,
}

/// Substitutions known to Jazzy's launch (and launch_ros) that rlshap launch does not run.
const UNSUPPORTED: &[&str] = &[
    "find-exec",
    "find-pkg-share",
    "find-pkg-prefix",
    "exec-in-pkg",
    "command",
    "eval",
    "dirname",
    "filename",
    "anon",
    "not",
    "and",
    "or",
    "any",
    "all",
    "equals",
    "if",
    "unless",
    "param",
    "path-join",
    "string-join",
    "boolean-substitution",
];

struct P<'a> {
    s: &'a [char],
    i: usize,
}

fn syntax(offset: usize, message: impl Into<String>) -> SyntaxError {
    SyntaxError {
        offset,
        message: message.into(),
    }
}

/// `replace_escaped_characters`: `\x` → `x` (not across a line break, like Python's `.`).
pub fn unescape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars().peekable();
    while let Some(c) = it.next() {
        if c == '\\' {
            match it.peek() {
                Some(&n) if n != '\n' => {
                    out.push(n);
                    it.next();
                }
                _ => out.push(c),
            }
        } else {
            out.push(c);
        }
    }
    out
}

impl P<'_> {
    fn peek(&self) -> Option<char> {
        self.s.get(self.i).copied()
    }
    fn at(&self, k: usize) -> Option<char> {
        self.s.get(self.i + k).copied()
    }
    fn prev(&self) -> Option<char> {
        self.i.checked_sub(1).and_then(|j| self.s.get(j).copied())
    }
    /// `$(` that starts a substitution (a `$` after a backslash is text).
    fn sub_starts(&self) -> bool {
        self.peek() == Some('$') && self.at(1) == Some('(') && self.prev() != Some('\\')
    }

    fn template(&mut self) -> Result<Vec<Frag>, SyntaxError> {
        let mut out = Vec::new();
        while self.peek().is_some() {
            if self.sub_starts() {
                out.push(Frag::Sub(self.substitution(Quote::None)?));
            } else {
                let start = self.i;
                while self.peek().is_some() && !self.sub_starts() {
                    self.i += 1;
                }
                let raw: String = self.s[start..self.i].iter().collect();
                out.push(Frag::Text(unescape(&raw), start));
            }
        }
        Ok(out)
    }

    fn substitution(&mut self, q: Quote) -> Result<Subst, SyntaxError> {
        let at = self.i;
        self.i += 2; // "$("
        let start = self.i;
        if !self.peek().is_some_and(|c| c.is_ascii_alphabetic()) {
            return Err(syntax(self.i, "a substitution name must follow '$('"));
        }
        while self
            .peek()
            .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            self.i += 1;
        }
        let name: String = self.s[start..self.i].iter().collect();
        let mut args = Vec::new();
        loop {
            match self.peek() {
                Some(')') => {
                    self.i += 1;
                    break;
                }
                Some(' ') => {
                    self.i += 1;
                    args.push(self.value(q)?);
                }
                Some(c) => {
                    return Err(syntax(
                        self.i,
                        format!(
                            "unexpected '{c}' in $({name} …): arguments are separated by one space"
                        ),
                    ))
                }
                None => return Err(syntax(at, format!("unclosed substitution $({name} …"))),
            }
        }
        let kind = match name.as_str() {
            "var" => SubstKind::Var,
            "env" => SubstKind::Env,
            n if UNSUPPORTED.contains(&n) => {
                return Err(syntax(
                    at,
                    format!("substitution $({n} …) is valid for ROS 2 launch but not supported by rlshap launch (supported: var, env)"),
                ))
            }
            n => return Err(syntax(at, format!("unknown substitution $({n} …)"))),
        };
        if args.is_empty() || args.len() > 2 {
            return Err(syntax(
                at,
                format!("$({name} …) takes 1 or 2 arguments, got {}", args.len()),
            ));
        }
        Ok(Subst { kind, args, at })
    }

    /// One argument of a substitution: unquoted parts, or one quoted template.
    fn value(&mut self, q: Quote) -> Result<Vec<Frag>, SyntaxError> {
        if q == Quote::None {
            if let Some(c @ ('\'' | '"')) = self.peek() {
                let quote = if c == '\'' {
                    Quote::Single
                } else {
                    Quote::Double
                };
                let open = self.i;
                self.i += 1;
                let mut out = Vec::new();
                loop {
                    match self.peek() {
                        None => {
                            return Err(syntax(
                                open,
                                format!("unclosed {c} in a substitution argument"),
                            ))
                        }
                        Some(x) if x == c && self.prev() != Some('\\') => {
                            self.i += 1;
                            return Ok(out);
                        }
                        _ if self.sub_starts() => out.push(Frag::Sub(self.substitution(quote)?)),
                        _ => {
                            let start = self.i;
                            while let Some(x) = self.peek() {
                                if self.sub_starts() || (x == c && self.prev() != Some('\\')) {
                                    break;
                                }
                                self.i += 1;
                            }
                            let raw: String = self.s[start..self.i].iter().collect();
                            out.push(Frag::Text(unescape(&raw), start));
                        }
                    }
                }
            }
        }
        // Unquoted (or inside a quoted template): parts up to a space or ')'.
        let mut out = Vec::new();
        loop {
            if self.sub_starts() {
                out.push(Frag::Sub(self.substitution(q)?));
                continue;
            }
            let start = self.i;
            while let Some(c) = self.peek() {
                let escaped = self.prev() == Some('\\');
                let stop = match c {
                    ' ' => true,
                    '(' | ')' => !escaped,
                    '$' => self.at(1) == Some('(') && !escaped,
                    '\'' => q == Quote::Single || (q == Quote::None && !escaped),
                    '"' => q == Quote::Double || (q == Quote::None && !escaped),
                    _ => false,
                };
                if stop {
                    break;
                }
                self.i += 1;
            }
            if self.i == start {
                break;
            }
            let raw: String = self.s[start..self.i].iter().collect();
            out.push(Frag::Text(unescape(&raw), start));
        }
        if out.is_empty() {
            return Err(syntax(self.i, "an empty substitution argument"));
        }
        Ok(out)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quote {
    None,
    Single,
    Double,
}

/// Parses a string attribute into text and substitutions.
pub fn parse_template(s: &str) -> Result<Vec<Frag>, SyntaxError> {
    let chars: Vec<char> = s.chars().collect();
    if chars.is_empty() {
        return Ok(vec![Frag::Text(String::new(), 0)]);
    }
    P { s: &chars, i: 0 }.template()
}

/// What substitutions read: the launch arguments and the environment.
pub struct Context<'a> {
    pub vars: &'a BTreeMap<String, String>,
    pub env: &'a dyn Fn(&str) -> Option<String>,
}

/// A substitution that cannot be evaluated.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalError {
    pub offset: usize,
    pub message: String,
}

/// Evaluates a template to its text.
pub fn eval(frags: &[Frag], cx: &Context) -> Result<String, EvalError> {
    let mut out = String::new();
    for f in frags {
        match f {
            Frag::Text(t, _) => out.push_str(t),
            Frag::Sub(s) => {
                let name = eval(&s.args[0], cx)?;
                let default = s.args.get(1).map(|d| eval(d, cx)).transpose()?;
                let v = match s.kind {
                    SubstKind::Var => cx.vars.get(&name).cloned().or(default).ok_or_else(|| {
                        EvalError {
                            offset: s.at,
                            message: format!(
                                "launch argument '{name}' is not declared before this point (declared: {})",
                                cx.vars.keys().cloned().collect::<Vec<_>>().join(", ")
                            ),
                        }
                    })?,
                    SubstKind::Env => (cx.env)(&name).or(default).ok_or_else(|| EvalError {
                        offset: s.at,
                        message: format!("environment variable '{name}' is not set (give a default: $(env {name} ''))"),
                    })?,
                };
                out.push_str(&v);
            }
        }
    }
    Ok(out)
}

/// POSIX `shlex.split` (whitespace split, no comments). Errors carry the character offset.
pub fn shlex_split(s: &str) -> Result<Vec<String>, SyntaxError> {
    #[derive(PartialEq, Clone, Copy)]
    enum St {
        Space,
        Word,
        Quote(char),
        Escape(Option<char>),
    }
    let ws = |c: char| matches!(c, ' ' | '\t' | '\r' | '\n');
    let mut out = Vec::new();
    let mut tok = String::new();
    let mut quoted = false;
    let mut st = St::Space;
    let mut quote_at = 0;
    for (i, c) in s.chars().enumerate() {
        match st {
            St::Space | St::Word => {
                if ws(c) {
                    if st == St::Word || quoted {
                        out.push(std::mem::take(&mut tok));
                        quoted = false;
                    }
                    st = St::Space;
                } else if c == '\'' || c == '"' {
                    st = St::Quote(c);
                    quote_at = i;
                } else if c == '\\' {
                    st = St::Escape(None);
                } else {
                    tok.push(c);
                    st = St::Word;
                }
            }
            St::Quote(q) => {
                quoted = true;
                if c == q {
                    st = St::Word;
                } else if q == '"' && c == '\\' {
                    st = St::Escape(Some('"'));
                } else {
                    tok.push(c);
                }
            }
            St::Escape(inside) => {
                if let Some(q) = inside {
                    if c != q && c != '\\' {
                        tok.push('\\');
                    }
                    tok.push(c);
                    st = St::Quote(q);
                } else {
                    tok.push(c);
                    st = St::Word;
                }
            }
        }
    }
    match st {
        St::Quote(q) => Err(syntax(
            quote_at,
            format!("no closing quotation: the {q} opened here is not closed within this text (a quote cannot span a $(…) substitution)"),
        )),
        St::Escape(_) => Err(syntax(s.chars().count(), "no escaped character after a final backslash")),
        St::Word => {
            out.push(tok);
            Ok(out)
        }
        St::Space => {
            if quoted {
                out.push(tok);
            }
            Ok(out)
        }
    }
}

/// `ExecuteProcess._parse_cmdline`: the arguments of a command, each a template.
pub fn split_cmdline(frags: Vec<Frag>) -> Result<Vec<Vec<Frag>>, SyntaxError> {
    let mut result: Vec<Vec<Frag>> = Vec::new();
    let mut arg: Vec<Frag> = Vec::new();
    for f in frags {
        match f {
            Frag::Text(text, at) => {
                let tokens = shlex_split(&text).map_err(|e| syntax(at + e.offset, e.message))?;
                let Some(first) = tokens.first() else {
                    result.push(std::mem::take(&mut arg));
                    continue;
                };
                if text.chars().next().is_some_and(char::is_whitespace) && !arg.is_empty() {
                    result.push(std::mem::take(&mut arg));
                }
                arg.push(Frag::Text(first.clone(), at));
                if tokens.len() > 1 {
                    result.push(std::mem::take(&mut arg));
                    arg.push(Frag::Text(tokens[tokens.len() - 1].clone(), at));
                }
                if tokens.len() > 2 {
                    result.extend(
                        tokens[1..tokens.len() - 1]
                            .iter()
                            .map(|t| vec![Frag::Text(t.clone(), at)]),
                    );
                }
                if text.chars().last().is_some_and(char::is_whitespace) {
                    result.push(std::mem::take(&mut arg));
                }
            }
            sub => arg.push(sub),
        }
    }
    if !arg.is_empty() {
        result.push(arg);
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(cmd: &str, vars: &[(&str, &str)]) -> Result<Vec<String>, String> {
        let vars: BTreeMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        let env = |n: &str| (n == "HOME_X").then(|| "/h".to_string());
        let cx = Context {
            vars: &vars,
            env: &env,
        };
        let t = parse_template(cmd).map_err(|e| format!("{}@{}", e.message, e.offset))?;
        split_cmdline(t)
            .map_err(|e| format!("{}@{}", e.message, e.offset))?
            .iter()
            .map(|a| eval(a, &cx).map_err(|e| e.message))
            .collect()
    }

    #[test]
    fn splits_like_jazzy() {
        let v = [("m", ""), ("b", "bags/x y")];
        assert_eq!(run("p --model $(var m)", &v).unwrap(), ["p", "--model", ""]);
        assert_eq!(
            run("p --out $(var b) -q", &v).unwrap(),
            ["p", "--out", "bags/x y", "-q"]
        );
        assert_eq!(
            run("p --x=$(var b)/z a b c", &v).unwrap(),
            ["p", "--x=bags/x y/z", "a", "b", "c"]
        );
        assert_eq!(run("p $(var m) $(var m)", &v).unwrap(), ["p", "", ""]);
        assert_eq!(run("p 'a b' \"c d\"", &v).unwrap(), ["p", "a b", "c d"]);
        // The frontend removes backslash escapes before shlex sees the text.
        assert!(run("p \"c\\\"d\"", &v).is_err());
        assert_eq!(run("p \"c\\\\\"d\"", &v).unwrap(), ["p", "c\"d"]);
        assert_eq!(
            run("p $(env HOME_X)/a $(env NOPE d) x$(env NOPE '')y", &v).unwrap(),
            ["p", "/h/a", "d", "xy"]
        );
        assert!(run("p $(optenv NOPE)", &v)
            .unwrap_err()
            .contains("unknown substitution"));
        assert_eq!(run("p \\$(var m)", &v).unwrap(), ["p", "$(var", "m)"]);
        assert_eq!(
            run("p $(var 'm') $(var zz 'dflt x')", &v).unwrap(),
            ["p", "", "dflt x"]
        );
    }

    #[test]
    fn quotes_around_a_substitution_do_not_close() {
        let e = run("p --output '$(var b)' --c x", &[("b", "x")]).unwrap_err();
        assert!(
            e.starts_with("no closing quotation") && e.ends_with("@11"),
            "{e}"
        );
        assert!(run("p $(var", &[]).unwrap_err().contains("unclosed"));
        assert!(run("p $(var  b)", &[]).is_err());
        assert!(run("p $(find-pkg-share x)", &[])
            .unwrap_err()
            .contains("not supported"));
        assert!(run("p $(var q)", &[]).unwrap_err().contains("not declared"));
        assert!(run("p $(env NOPE)", &[]).unwrap_err().contains("not set"));
        assert!(run("p x\\", &[]).is_err());
    }
}
