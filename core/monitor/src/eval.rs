//! Compiling rules to small evaluation programs and running them step by step.
//!
//! Every condition evaluates to a **robustness** value in the spirit of past-time STL
//! (quantitative semantics as in rtamt, Reelay and R2U2): positive when the condition holds,
//! negative when it does not, its size how far the signals are from the boundary.
//!
//! | form | robustness at step t |
//! |---|---|
//! | `a > b`, `a >= b` / `a < b`, `a <= b` | `a − b` / `b − a` |
//! | `a == b` / `a != b` | `−\|a − b\|` / `\|a − b\|` |
//! | `φ and ψ` / `φ or ψ` / `not φ` / `φ implies ψ` | `min` / `max` / `−φ` / `max(−φ, ψ)` |
//! | `historically[W](φ)` | min of φ over the window; before a full window has been seen, at most 0 |
//! | `once[W](φ)` | max of φ over the window |
//! | `atleast[k, W](φ)` | k-th largest φ over the window (k = 1: `once`); with fewer than k samples, at most 0 |
//! | `since(φ, ψ)` | `s_t = max(ψ_t, min(φ_t, s_{t−1}))`, `s_{−1} = −∞` (ψ held at some step and φ at every step since) |
//! | `rise(φ)` / `fall(φ)` | `min(φ_t, −φ_{t−1})` / `min(−φ_t, φ_{t−1})`; at the first step `φ_0` / `−\|φ_0\|` |
//! | `prev(x)`, `delta(x)` | `x_{t−1}` (first step: `x_0`), `x_t − x_{t−1}` |
//! | `mean[W](x)`, `max[W](x)`, `min[W](x)` | over the window's samples |
//!
//! Windows: `[N]` is the last N evaluations (this one included), `[2s]` every evaluation whose
//! stamp lies in `[t − 2 s, t]`. All state restarts with each episode.
//!
//! A rule **fires** when its robustness becomes > 0 and **clears** after `clear.steps`
//! consecutive evaluations below `−clear.margin` (hysteresis). The margin reported with each
//! evaluation and event is the robustness.

use crate::expr::{self, Ast, BinOp, Param, Span};
use crate::record::{Background, Record, RecordError};
use crate::rules::{Clear, Ctx, Foreach, Located, RuleDef, RuleError, RuleSet, Severity};
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};

/// Fixed signals, in slot order.
const FIXED: [&str; 20] = [
    "action",
    "model_output",
    "base_value",
    "residual",
    "shap_sum",
    "status",
    "top_feature",
    "top_shap",
    "top_flip",
    "flip_margin",
    "state_delta",
    "bg_outside",
    "bg_distance",
    "position",
    "acceleration",
    "jerk",
    "power",
    "time",
    "episode_time",
    "step",
];
const S_TOP_FLIP: usize = 8;
const S_BG_OUTSIDE: usize = 11;
const S_BG_DISTANCE: usize = 12;
const NF: usize = FIXED.len();

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ty {
    Num,
    Bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Win {
    Steps(usize),
    Secs(f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Const(f64),
    Slot(usize),
    RuleRef(usize),
    Neg(usize),
    Abs(usize),
    Bin(BinOp, usize, usize),
    Min(usize, usize),
    Max(usize, usize),
    Prev(usize),
    Delta(usize),
    Rise(usize),
    Fall(usize),
    Hist(Win, usize),
    Once(Win, usize),
    AtLeast(usize, Win, usize),
    Since(usize, usize),
    WMean(Win, usize),
    WMax(Win, usize),
    WMin(Win, usize),
}

/// Where a message placeholder takes its value.
#[derive(Debug, Clone, PartialEq)]
enum Src {
    Slot(usize),
    Margin,
    Step,
    Episode,
    Time,
    Top,
    Text(String),
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Fmt {
    plus: bool,
    prec: Option<usize>,
    exp: bool,
}

#[derive(Debug, Clone, PartialEq)]
enum Seg {
    Lit(String),
    Val(Src, Fmt),
}

/// A compiled rule.
#[derive(Debug, Clone)]
pub(crate) struct CRule {
    pub id: String,
    pub severity: Severity,
    pub features: Vec<String>,
    pub rationale: String,
    message: Vec<Seg>,
    clear: Clear,
    ops: Vec<Op>,
    uses_background: bool,
}

#[derive(Debug, Clone)]
pub(crate) struct Compiled {
    rules: Vec<CRule>,
    /// Evaluation order: every rule after the rules it refers to.
    order: Vec<usize>,
    features: Vec<String>,
}

struct Builder<'a> {
    cx: &'a Ctx<'a>,
    def: &'a RuleDef,
    id: &'a str,
    feature: Option<&'a str>,
    features: &'a [String],
    ids: &'a BTreeMap<String, usize>,
    families: &'a [String],
    has_reference: bool,
    ops: Vec<Op>,
    refs: Vec<(usize, Span)>,
    uses_background: bool,
}

impl Builder<'_> {
    fn err(&self, l: &Located, at: usize, msg: impl Into<String>) -> RuleError {
        self.cx.at(self.cx.inside(l, at), Some(self.id), msg)
    }

    fn push(&mut self, op: Op) -> usize {
        self.ops.push(op);
        self.ops.len() - 1
    }

    fn name(&self, raw: &str) -> Result<String, String> {
        if raw.contains('$') {
            match self.feature {
                Some(f) => Ok(raw.replace("$f", f)),
                None => Err(format!(
                    "'{raw}': $f is only defined in a rule with 'foreach'"
                )),
            }
        } else {
            Ok(raw.to_string())
        }
    }

    fn feature_index(&self, f: &str, full: &str) -> Result<usize, String> {
        self.features.iter().position(|x| x == f).ok_or_else(|| {
            format!(
                "unknown feature '{f}' in '{full}' (features: {})",
                self.features.join(", ")
            )
        })
    }

    /// A signal name → its slot and type.
    fn slot(&mut self, raw: &str) -> Result<(usize, Ty), String> {
        let name = self.name(raw)?;
        let n = self.features.len();
        if let Some(i) = FIXED.iter().position(|f| *f == name) {
            if i == S_BG_OUTSIDE || i == S_BG_DISTANCE {
                self.uses_background = true;
            }
            let ty = if i == S_TOP_FLIP { Ty::Bool } else { Ty::Num };
            return Ok((i, ty));
        }
        if let Some((group, f)) = name.split_once('.') {
            let base = match group {
                "norm" => NF + n,
                "shap" => NF + 2 * n,
                "ref" => {
                    if !self.has_reference {
                        return Err(format!(
                            "'{name}' needs a reference profile: add 'reference: FILE' to the rules file"
                        ));
                    }
                    NF + 3 * n
                }
                _ => {
                    return Err(format!(
                        "unknown signal '{name}' (prefixes: shap., norm., ref., rule.)"
                    ))
                }
            };
            return Ok((base + self.feature_index(f, &name)?, Ty::Num));
        }
        if let Some(i) = self.features.iter().position(|x| *x == name) {
            return Ok((NF + i, Ty::Num));
        }
        Err(format!(
            "unknown signal '{name}' (a feature: {}; or one of {})",
            self.features.join(", "),
            FIXED.join(", ")
        ))
    }

    fn window(&self, l: &Located, span: Span, p: Param) -> Result<Win, RuleError> {
        match p {
            Param::Steps(v) if v >= 1.0 && v.fract() == 0.0 && v <= 1e6 => {
                Ok(Win::Steps(v as usize))
            }
            Param::Secs(s) if s > 0.0 && s.is_finite() => Ok(Win::Secs(s)),
            _ => Err(self.err(
                l,
                span.start,
                "a window is a whole number of steps ≥ 1 or a duration > 0 such as 2s",
            )),
        }
    }

    fn build(&mut self, l: &Located, a: &Ast) -> Result<(usize, Ty), RuleError> {
        let want = |b: &Self, ty: Ty, got: Ty, sp: Span, what: &str| -> Result<(), RuleError> {
            if ty == got {
                Ok(())
            } else {
                let (w, g) = match ty {
                    Ty::Bool => ("a condition", "a number"),
                    Ty::Num => ("a number", "a condition"),
                };
                Err(b.err(l, sp.start, format!("{what} needs {w} here, not {g}")))
            }
        };
        Ok(match a {
            Ast::Num(v, _) => (self.push(Op::Const(*v)), Ty::Num),
            Ast::Name(n, sp) => {
                if let Some(target) = n.strip_prefix("rule.") {
                    let target = self.name(target).map_err(|e| self.err(l, sp.start, e))?;
                    let Some(&j) = self.ids.get(&target) else {
                        let hint = if self.families.contains(&target) {
                            format!(" ('{target}' is a per-feature rule: name one, e.g. {target}.<feature>)")
                        } else {
                            String::new()
                        };
                        return Err(self.err(
                            l,
                            sp.start,
                            format!("unknown rule '{target}'{hint}"),
                        ));
                    };
                    self.refs.push((j, *sp));
                    (self.push(Op::RuleRef(j)), Ty::Bool)
                } else {
                    let (s, ty) = self.slot(n).map_err(|e| self.err(l, sp.start, e))?;
                    (self.push(Op::Slot(s)), ty)
                }
            }
            Ast::Neg(x, sp) => {
                let (i, t) = self.build(l, x)?;
                want(self, Ty::Num, t, *sp, "'-'")?;
                (self.push(Op::Neg(i)), Ty::Num)
            }
            Ast::Not(x, sp) => {
                let (i, t) = self.build(l, x)?;
                want(self, Ty::Bool, t, *sp, "'not'")?;
                (self.push(Op::Neg(i)), Ty::Bool)
            }
            Ast::Bin(op, x, y, sp) => {
                let (i, ti) = self.build(l, x)?;
                let (j, tj) = self.build(l, y)?;
                let what = format!("'{op}'");
                match op {
                    BinOp::Add | BinOp::Sub | BinOp::Mul | BinOp::Div => {
                        want(self, Ty::Num, ti, x.span(), &what)?;
                        want(self, Ty::Num, tj, y.span(), &what)?;
                        (self.push(Op::Bin(*op, i, j)), Ty::Num)
                    }
                    BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge | BinOp::Eq | BinOp::Ne => {
                        want(self, Ty::Num, ti, x.span(), &what)?;
                        want(self, Ty::Num, tj, y.span(), &what)?;
                        (self.push(Op::Bin(*op, i, j)), Ty::Bool)
                    }
                    BinOp::And | BinOp::Or | BinOp::Implies => {
                        want(self, Ty::Bool, ti, x.span(), &what)?;
                        want(self, Ty::Bool, tj, y.span(), &what)?;
                        let _ = sp;
                        (self.push(Op::Bin(*op, i, j)), Ty::Bool)
                    }
                }
            }
            Ast::Call {
                name,
                params,
                args,
                span,
            } => self.call(l, name, params.as_deref(), args, *span)?,
        })
    }

    fn call(
        &mut self,
        l: &Located,
        name: &str,
        params: Option<&[Param]>,
        args: &[Ast],
        span: Span,
    ) -> Result<(usize, Ty), RuleError> {
        // (arguments' types, result type, number of window parameters)
        use Ty::{Bool as B, Num as N};
        let (arg_tys, out, nparams): (&[Ty], Ty, usize) = match (name, params.is_some()) {
            ("abs", false) | ("prev", false) | ("delta", false) => (&[N], N, 0),
            ("min", false) | ("max", false) => (&[N, N], N, 0),
            ("rise", false) | ("fall", false) => (&[B], B, 0),
            ("since", false) => (&[B, B], B, 0),
            ("historically", true) | ("once", true) => (&[B], B, 1),
            ("atleast", true) => (&[B], B, 2),
            ("mean", true) | ("max", true) | ("min", true) => (&[N], N, 1),
            ("historically" | "once" | "atleast" | "mean", false) => {
                return Err(self.err(l, span.start, format!("'{name}' needs a window: {name}[5](…) or {name}[2s](…)")))
            }
            _ => {
                return Err(self.err(
                    l,
                    span.start,
                    format!("unknown operator '{name}' (abs, min, max, prev, delta, rise, fall, since, historically[W], once[W], atleast[k, W], mean[W], max[W], min[W])"),
                ))
            }
        };
        let ps = params.unwrap_or(&[]);
        if ps.len() != nparams {
            return Err(self.err(
                l,
                span.start,
                format!(
                    "'{name}' takes {nparams} parameter(s) in brackets, got {}",
                    ps.len()
                ),
            ));
        }
        if args.len() != arg_tys.len() {
            return Err(self.err(
                l,
                span.start,
                format!(
                    "'{name}' takes {} argument(s), got {}",
                    arg_tys.len(),
                    args.len()
                ),
            ));
        }
        let mut ix = Vec::new();
        for (a, &t) in args.iter().zip(arg_tys) {
            let (i, got) = self.build(l, a)?;
            // prev() keeps the type of its argument.
            if name == "prev" {
                ix.push(i);
                return Ok((self.push(Op::Prev(i)), got));
            }
            if got != t {
                let w = if t == Ty::Bool {
                    "a condition"
                } else {
                    "a number"
                };
                return Err(self.err(l, a.span().start, format!("'{name}' needs {w} here")));
            }
            ix.push(i);
        }
        let op = match name {
            "abs" => Op::Abs(ix[0]),
            "delta" => Op::Delta(ix[0]),
            "min" if params.is_none() => Op::Min(ix[0], ix[1]),
            "max" if params.is_none() => Op::Max(ix[0], ix[1]),
            "rise" => Op::Rise(ix[0]),
            "fall" => Op::Fall(ix[0]),
            "since" => Op::Since(ix[0], ix[1]),
            "historically" => Op::Hist(self.window(l, span, ps[0])?, ix[0]),
            "once" => Op::Once(self.window(l, span, ps[0])?, ix[0]),
            "atleast" => {
                let k = match ps[0] {
                    Param::Steps(k) if k >= 1.0 && k.fract() == 0.0 && k <= 1e6 => k as usize,
                    _ => {
                        return Err(self.err(
                            l,
                            span.start,
                            "atleast[k, W]: k is a whole number ≥ 1",
                        ))
                    }
                };
                Op::AtLeast(k, self.window(l, span, ps[1])?, ix[0])
            }
            "mean" => Op::WMean(self.window(l, span, ps[0])?, ix[0]),
            "max" => Op::WMax(self.window(l, span, ps[0])?, ix[0]),
            _ => Op::WMin(self.window(l, span, ps[0])?, ix[0]),
        };
        Ok((self.push(op), out))
    }

    fn message(&mut self, l: &Located) -> Result<Vec<Seg>, RuleError> {
        let t = &l.text;
        let mut segs = Vec::new();
        let mut lit = String::new();
        let mut i = 0;
        let b = t.as_bytes();
        while i < b.len() {
            if t[i..].starts_with("{{") {
                lit.push('{');
                i += 2;
            } else if t[i..].starts_with("}}") {
                lit.push('}');
                i += 2;
            } else if b[i] == b'{' {
                let Some(end) = t[i..].find('}') else {
                    return Err(self.err(l, i, "'{' without '}' (write '{{' for a brace)"));
                };
                let inner = &t[i + 1..i + end];
                let (name, spec) = inner.split_once(':').unwrap_or((inner, ""));
                let name = name.trim();
                let src = match name {
                    "margin" => Src::Margin,
                    "step" => Src::Step,
                    "episode" => Src::Episode,
                    "time" => Src::Time,
                    "top" => Src::Top,
                    "rule" => Src::Text(self.id.to_string()),
                    "feature" => match self.feature {
                        Some(f) => Src::Text(f.to_string()),
                        None => {
                            return Err(self.err(
                                l,
                                i + 1,
                                "{feature} is only defined in a rule with 'foreach'",
                            ))
                        }
                    },
                    _ => Src::Slot(self.slot(name).map_err(|e| self.err(l, i + 1, e))?.0),
                };
                let mut f = Fmt::default();
                let mut s = spec.trim();
                if let Some(r) = s.strip_prefix('+') {
                    f.plus = true;
                    s = r;
                }
                if let Some(r) = s.strip_suffix('e') {
                    f.exp = true;
                    s = r;
                }
                if let Some(r) = s.strip_prefix('.') {
                    match r.parse::<usize>() {
                        Ok(p) if p <= 17 => f.prec = Some(p),
                        _ => {
                            return Err(self.err(
                                l,
                                i + 1,
                                format!("bad format '{spec}' (e.g. .2, +.3, .1e)"),
                            ))
                        }
                    }
                } else if !s.is_empty() {
                    return Err(self.err(
                        l,
                        i + 1,
                        format!("bad format '{spec}' (e.g. .2, +.3, .1e)"),
                    ));
                }
                if !lit.is_empty() {
                    segs.push(Seg::Lit(std::mem::take(&mut lit)));
                }
                segs.push(Seg::Val(src, f));
                i += end + 1;
            } else if b[i] == b'}' {
                return Err(self.err(l, i, "'}' without '{' (write '}}' for a brace)"));
            } else {
                let ch = t[i..].chars().next().unwrap_or(' ');
                lit.push(ch);
                i += ch.len_utf8();
            }
        }
        if !lit.is_empty() {
            segs.push(Seg::Lit(lit));
        }
        Ok(segs)
    }
}

/// Compiles every rule (foreach rules expanded over `features`), checks rule references for
/// cycles and orders the rules for evaluation.
pub(crate) fn compile_rules(
    cx: &Ctx,
    set: &RuleSet,
    features: &[String],
    background: bool,
) -> Result<Compiled, RuleError> {
    // Expand foreach rules: (definition, feature).
    let mut expanded: Vec<(&RuleDef, Option<String>)> = Vec::new();
    let mut families = Vec::new();
    for d in &set.rules {
        match &d.foreach {
            None => expanded.push((d, None)),
            Some(fe) => {
                families.push(d.id.clone());
                let list: Vec<String> = match fe {
                    Foreach::All => features.to_vec(),
                    Foreach::List(v) => {
                        let mut out = Vec::new();
                        for f in v {
                            if !features.contains(&f.text) {
                                return Err(cx.at(
                                    f.pos,
                                    Some(&d.id),
                                    format!(
                                        "foreach: unknown feature '{}' (features: {})",
                                        f.text,
                                        features.join(", ")
                                    ),
                                ));
                            }
                            out.push(f.text.clone());
                        }
                        out
                    }
                };
                expanded.extend(list.into_iter().map(|f| (d, Some(f))));
            }
        }
    }
    let ids: BTreeMap<String, usize> = expanded
        .iter()
        .enumerate()
        .map(|(i, (d, f))| (expanded_id(&d.id, f.as_deref()), i))
        .collect();
    let mut rules = Vec::new();
    let mut edges: Vec<Vec<(usize, Span)>> = Vec::new();
    for (d, f) in &expanded {
        let id = expanded_id(&d.id, f.as_deref());
        let mut b = Builder {
            cx,
            def: d,
            id: &id,
            feature: f.as_deref(),
            features,
            ids: &ids,
            families: &families,
            has_reference: set.reference.is_some(),
            ops: Vec::new(),
            refs: Vec::new(),
            uses_background: false,
        };
        let ast = expr::parse(&d.when.text).map_err(|e| b.err(&d.when, e.at, e.message))?;
        let (_, ty) = b.build(&d.when, &ast)?;
        if ty != Ty::Bool {
            return Err(b.err(&d.when, 0, "'when' must be a condition (a comparison, and/or, a temporal operator), not a number"));
        }
        let message = b.message(&d.message)?;
        let mut feats = Vec::new();
        for l in &d.features {
            let name = b.name(&l.text).map_err(|e| cx.at(l.pos, Some(&id), e))?;
            if !features.contains(&name) {
                return Err(cx.at(
                    l.pos,
                    Some(&id),
                    format!(
                        "features: unknown feature '{name}' (features: {})",
                        features.join(", ")
                    ),
                ));
            }
            feats.push(name);
        }
        if feats.is_empty() {
            if let Some(f) = f {
                feats.push(f.clone());
            }
        }
        let _ = b.def;
        edges.push(std::mem::take(&mut b.refs));
        let (ops, uses_background) = (std::mem::take(&mut b.ops), b.uses_background);
        rules.push(CRule {
            id: id.clone(),
            severity: d.severity,
            features: feats,
            rationale: d.rationale.clone(),
            message,
            clear: d.clear,
            uses_background: uses_background && !background,
            ops,
        });
    }
    // Topological order by depth-first search; a back edge is a cycle.
    let n = rules.len();
    let mut mark = vec![0u8; n];
    let mut order = Vec::with_capacity(n);
    fn visit(
        i: usize,
        edges: &[Vec<(usize, Span)>],
        mark: &mut [u8],
        order: &mut Vec<usize>,
        path: &mut Vec<usize>,
    ) -> Result<(), Vec<usize>> {
        if mark[i] == 2 {
            return Ok(());
        }
        if mark[i] == 1 {
            let start = path.iter().position(|&p| p == i).unwrap_or(0);
            let mut cyc = path[start..].to_vec();
            cyc.push(i);
            return Err(cyc);
        }
        mark[i] = 1;
        path.push(i);
        for &(j, _) in &edges[i] {
            visit(j, edges, mark, order, path)?;
        }
        path.pop();
        mark[i] = 2;
        order.push(i);
        Ok(())
    }
    for i in 0..n {
        let mut path = Vec::new();
        if let Err(cyc) = visit(i, &edges, &mut mark, &mut order, &mut path) {
            let first = cyc[0];
            let names: Vec<&str> = cyc.iter().map(|&k| rules[k].id.as_str()).collect();
            let def = expanded[first].0;
            // Point at the reference that closes the cycle in the first rule.
            let at = edges[first]
                .iter()
                .find(|(j, _)| Some(j) == cyc.get(1))
                .map_or(def.when.pos, |(_, sp)| cx.inside(&def.when, sp.start));
            return Err(cx.at(
                at,
                Some(&rules[first].id),
                format!(
                    "rules refer to each other in a cycle: {}",
                    names.join(" → ")
                ),
            ));
        }
    }
    Ok(Compiled {
        rules,
        order,
        features: features.to_vec(),
    })
}

fn expanded_id(id: &str, f: Option<&str>) -> String {
    match f {
        Some(f) => format!("{id}.{f}"),
        None => id.to_string(),
    }
}

// ---------------------------------------------------------------------------------------------
// Running.

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EventKind {
    Fired,
    Cleared,
}

/// A rule fired or cleared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    pub rule: String,
    pub severity: Severity,
    pub kind: EventKind,
    pub episode: u32,
    pub step: u32,
    /// Stamp of the step (s).
    pub time: f64,
    /// Robustness at this step: > 0 how far past the boundary, < 0 how far below.
    pub margin: f64,
    pub message: String,
    pub features: Vec<String>,
}

/// Per-rule counts over the records seen.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RuleStats {
    pub evaluations: u64,
    /// Evaluations with robustness > 0.
    pub holding: u64,
    pub fired: u64,
    /// Evaluations spent active (fired and not yet cleared).
    pub active_steps: u64,
    /// Largest robustness seen (null before the first evaluation).
    pub max_margin: Option<f64>,
    /// Evaluations whose robustness was undefined (NaN, e.g. 0/0): they change nothing.
    pub undefined: u64,
}

/// A rule's identity and state, for reports and `/diagnostics`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RuleStatus {
    pub id: String,
    pub severity: Severity,
    pub features: Vec<String>,
    pub rationale: String,
    pub active: bool,
    /// Robustness of the last evaluation.
    pub margin: Option<f64>,
    /// Why the rule does not run (e.g. no background set), if it does not.
    pub disabled: Option<String>,
    pub stats: RuleStats,
}

#[derive(Debug, Clone, Default)]
struct Window {
    buf: VecDeque<(f64, f64)>,
    seen: u64,
    first_t: f64,
}

impl Window {
    fn push(&mut self, w: Win, t: f64, v: f64) {
        if self.seen == 0 {
            self.first_t = t;
        }
        self.seen += 1;
        self.buf.push_back((t, v));
        match w {
            Win::Steps(n) => {
                while self.buf.len() > n {
                    self.buf.pop_front();
                }
            }
            Win::Secs(s) => {
                while self.buf.front().is_some_and(|&(t0, _)| t0 < t - s - 1e-9) {
                    self.buf.pop_front();
                }
            }
        }
    }

    fn complete(&self, w: Win, t: f64) -> bool {
        match w {
            Win::Steps(n) => self.seen >= n as u64,
            Win::Secs(s) => t - self.first_t >= s - 1e-9,
        }
    }

    fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.buf.iter().map(|&(_, v)| v)
    }
}

#[derive(Debug, Clone, Default)]
struct NodeState {
    last: Option<f64>,
    win: Window,
}

struct RunRule {
    c: CRule,
    state: Vec<NodeState>,
    vals: Vec<f64>,
    active: bool,
    below: u32,
    margin: Option<f64>,
    stats: RuleStats,
}

/// The monitor: rules bound to the explanations' features, evaluated record by record.
pub struct Monitor {
    rules: Vec<RunRule>,
    order: Vec<usize>,
    features: Vec<String>,
    background: Option<Background>,
    reference: Vec<f64>,
    frame: Vec<f64>,
    robs: Vec<f64>,
    scratch: Vec<f64>,
    prev: Option<(u32, u32, f64)>,
    episode_t0: f64,
    prev_norm: Vec<f64>,
    prev_top: Option<usize>,
    events: Vec<Event>,
    records: u64,
}

impl Monitor {
    /// Binds `rules` to explanations whose features are `features` (in their order).
    /// Rules that need a background set are disabled without one.
    pub fn new(
        rules: &RuleSet,
        features: &[String],
        background: Option<Background>,
    ) -> Result<Monitor, RuleError> {
        if let Some(b) = &background {
            if b.n_features() != features.len() {
                return Err(RuleError {
                    file: rules.file.clone(),
                    line: 0,
                    col: 0,
                    rule: None,
                    message: format!(
                        "the background set has {} features, the explanations {}",
                        b.n_features(),
                        features.len()
                    ),
                });
            }
        }
        let c = rules.compile(features, background.is_some())?;
        let reference = features
            .iter()
            .map(|f| {
                rules
                    .reference
                    .as_ref()
                    .and_then(|p| p.mean_abs_shap.get(f).copied())
                    .unwrap_or(0.0)
            })
            .collect();
        let n = features.len();
        let nrules = c.rules.len();
        Ok(Monitor {
            rules: c
                .rules
                .into_iter()
                .map(|c| RunRule {
                    state: vec![NodeState::default(); c.ops.len()],
                    vals: vec![0.0; c.ops.len()],
                    c,
                    active: false,
                    below: 0,
                    margin: None,
                    stats: RuleStats::default(),
                })
                .collect(),
            order: c.order,
            features: c.features,
            background,
            reference,
            frame: vec![0.0; NF + 4 * n],
            robs: vec![0.0; nrules],
            scratch: Vec::new(),
            prev: None,
            episode_t0: 0.0,
            prev_norm: Vec::new(),
            prev_top: None,
            events: Vec::new(),
            records: 0,
        })
    }

    pub fn features(&self) -> &[String] {
        &self.features
    }

    /// Records evaluated so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// The rules' current state, in file order (foreach rules expanded).
    pub fn status(&self) -> Vec<RuleStatus> {
        self.rules
            .iter()
            .map(|r| RuleStatus {
                id: r.c.id.clone(),
                severity: r.c.severity,
                features: r.c.features.clone(),
                rationale: r.c.rationale.clone(),
                active: r.active,
                margin: r.margin,
                disabled: r.c.uses_background.then(|| {
                    "needs the explainer's background set, which is not available".to_string()
                }),
                stats: r.stats.clone(),
            })
            .collect()
    }

    fn reset(&mut self, t: f64) {
        for r in &mut self.rules {
            r.state.iter_mut().for_each(|s| *s = NodeState::default());
            r.below = 0;
        }
        self.episode_t0 = t;
        self.prev_norm.clear();
        self.prev_top = None;
    }

    fn fill_frame(&mut self, r: &Record) {
        let n = self.features.len();
        let f = &mut self.frame;
        let abs: Vec<f64> = r.shap.iter().map(|x| x.abs()).collect();
        let (mut top, mut best) = (0usize, f64::NEG_INFINITY);
        for (i, &a) in abs.iter().enumerate() {
            if a > best {
                best = a;
                top = i;
            }
        }
        let second = abs
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != top)
            .map(|(_, &a)| a)
            .fold(0.0, f64::max);
        let flip = match self.prev_top {
            Some(p) if p != top => abs[top] - abs.get(p).copied().unwrap_or(0.0),
            _ => -(abs.get(top).copied().unwrap_or(0.0) - second),
        };
        let delta = if self.prev_norm.len() == n {
            r.normalized
                .iter()
                .zip(&self.prev_norm)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        } else {
            0.0
        };
        let (bg_out, bg_near) = match &self.background {
            Some(b) => (b.outside(&r.normalized), b.nearest(&r.normalized)),
            None => (0.0, 0.0),
        };
        let fixed = [
            r.action,
            r.model_output,
            r.base_value,
            r.residual,
            r.shap.iter().sum(),
            f64::from(r.status.unwrap_or(0)),
            top as f64,
            if n > 0 { best } else { 0.0 },
            flip,
            flip,
            delta,
            bg_out,
            bg_near,
            r.position,
            r.acceleration,
            r.jerk,
            r.power,
            r.time,
            r.time - self.episode_t0,
            f64::from(r.step),
        ];
        f[..NF].copy_from_slice(&fixed);
        f[NF..NF + n].copy_from_slice(&r.features);
        f[NF + n..NF + 2 * n].copy_from_slice(&r.normalized);
        f[NF + 2 * n..NF + 3 * n].copy_from_slice(&r.shap);
        f[NF + 3 * n..NF + 4 * n].copy_from_slice(&self.reference);
        self.prev_norm.clear();
        self.prev_norm.extend_from_slice(&r.normalized);
        self.prev_top = (n > 0).then_some(top);
    }

    /// Evaluates every rule on the next record and returns the events it caused. Records must
    /// come in step order within an episode; a new episode restarts all temporal state (rules
    /// still active are cleared first). A malformed or out-of-order record is an error and
    /// changes nothing.
    pub fn step(&mut self, r: &Record) -> Result<&[Event], RecordError> {
        self.events.clear();
        r.check(self.features.len())?;
        match self.prev {
            Some((ep, st, t)) if ep == r.episode => {
                if r.step <= st || r.time < t {
                    return Err(RecordError::OutOfOrder {
                        episode: ep,
                        step: r.step,
                        time: r.time,
                        prev_step: st,
                        prev_time: t,
                    });
                }
            }
            Some(_) => {
                for k in 0..self.rules.len() {
                    if self.rules[k].active {
                        self.rules[k].active = false;
                        let rr = &self.rules[k];
                        let (ep, st, t) = self.prev.unwrap_or_default();
                        self.events.push(Event {
                            rule: rr.c.id.clone(),
                            severity: rr.c.severity,
                            kind: EventKind::Cleared,
                            episode: ep,
                            step: st,
                            time: t,
                            margin: 0.0,
                            message: format!("cleared: episode {ep} ended"),
                            features: rr.c.features.clone(),
                        });
                    }
                }
                self.reset(r.time);
            }
            None => self.reset(r.time),
        }
        self.prev = Some((r.episode, r.step, r.time));
        self.records += 1;
        self.fill_frame(r);
        for oi in 0..self.order.len() {
            let k = self.order[oi];
            if self.rules[k].c.uses_background {
                continue;
            }
            let rob = eval_rule(
                &mut self.rules[k],
                &self.frame,
                &self.robs,
                r.time,
                &mut self.scratch,
            );
            self.robs[k] = rob;
            let rr = &mut self.rules[k];
            rr.stats.evaluations += 1;
            if rob.is_nan() {
                rr.stats.undefined += 1;
                continue;
            }
            rr.margin = Some(rob);
            rr.stats.max_margin = Some(rr.stats.max_margin.map_or(rob, |m| m.max(rob)));
            if rob > 0.0 {
                rr.stats.holding += 1;
            }
            let kind = if !rr.active {
                (rob > 0.0).then_some(EventKind::Fired)
            } else if rob < -rr.c.clear.margin {
                rr.below += 1;
                (rr.below >= rr.c.clear.steps).then_some(EventKind::Cleared)
            } else {
                rr.below = 0;
                None
            };
            match kind {
                Some(EventKind::Fired) => {
                    rr.active = true;
                    rr.below = 0;
                    rr.stats.fired += 1;
                }
                Some(EventKind::Cleared) => {
                    rr.active = false;
                    rr.below = 0;
                }
                None => {}
            }
            if rr.active {
                rr.stats.active_steps += 1;
            }
            if let Some(kind) = kind {
                let body = render(&rr.c.message, &self.frame, &self.features, rob, r);
                let message = match kind {
                    EventKind::Fired => body,
                    EventKind::Cleared => format!("cleared: {body}"),
                };
                self.events.push(Event {
                    rule: rr.c.id.clone(),
                    severity: rr.c.severity,
                    kind,
                    episode: r.episode,
                    step: r.step,
                    time: r.time,
                    margin: rob,
                    message,
                    features: rr.c.features.clone(),
                });
            }
        }
        Ok(&self.events)
    }
}

fn eval_rule(rr: &mut RunRule, frame: &[f64], robs: &[f64], t: f64, scratch: &mut Vec<f64>) -> f64 {
    let RunRule { c, state, vals, .. } = rr;
    for (i, op) in c.ops.iter().enumerate() {
        let st = &mut state[i];
        let v = match *op {
            Op::Const(x) => x,
            Op::Slot(s) => frame[s],
            Op::RuleRef(j) => robs[j],
            Op::Neg(a) => -vals[a],
            Op::Abs(a) => vals[a].abs(),
            Op::Min(a, b) => vals[a].min(vals[b]),
            Op::Max(a, b) => vals[a].max(vals[b]),
            Op::Bin(op, a, b) => {
                let (x, y) = (vals[a], vals[b]);
                match op {
                    BinOp::Add => x + y,
                    BinOp::Sub => x - y,
                    BinOp::Mul => x * y,
                    BinOp::Div => x / y,
                    BinOp::Gt | BinOp::Ge => x - y,
                    BinOp::Lt | BinOp::Le => y - x,
                    BinOp::Eq => -(x - y).abs(),
                    BinOp::Ne => (x - y).abs(),
                    BinOp::And => nan_min(x, y),
                    BinOp::Or => nan_max(x, y),
                    BinOp::Implies => nan_max(-x, y),
                }
            }
            Op::Prev(a) => {
                let out = st.last.unwrap_or(vals[a]);
                st.last = Some(vals[a]);
                out
            }
            Op::Delta(a) => {
                let out = vals[a] - st.last.unwrap_or(vals[a]);
                st.last = Some(vals[a]);
                out
            }
            Op::Rise(a) => {
                let out = match st.last {
                    Some(p) => nan_min(vals[a], -p),
                    None => vals[a],
                };
                st.last = Some(vals[a]);
                out
            }
            Op::Fall(a) => {
                let out = match st.last {
                    Some(p) => nan_min(-vals[a], p),
                    None => -vals[a].abs(),
                };
                st.last = Some(vals[a]);
                out
            }
            Op::Since(a, b) => {
                let prev = st.last.unwrap_or(f64::NEG_INFINITY);
                let out = nan_max(vals[b], nan_min(vals[a], prev));
                st.last = Some(out);
                out
            }
            Op::Hist(w, a) => {
                st.win.push(w, t, vals[a]);
                let m = st.win.values().fold(f64::INFINITY, nan_min);
                if st.win.complete(w, t) {
                    m
                } else {
                    m.min(0.0)
                }
            }
            Op::Once(w, a) => {
                st.win.push(w, t, vals[a]);
                st.win.values().fold(f64::NEG_INFINITY, nan_max)
            }
            Op::AtLeast(k, w, a) => {
                st.win.push(w, t, vals[a]);
                scratch.clear();
                scratch.extend(st.win.values());
                if scratch.iter().any(|x| x.is_nan()) {
                    f64::NAN
                } else if scratch.len() < k {
                    scratch
                        .iter()
                        .copied()
                        .fold(f64::INFINITY, f64::min)
                        .min(0.0)
                } else {
                    let idx = k - 1;
                    scratch.select_nth_unstable_by(idx, |x, y| y.total_cmp(x));
                    scratch[idx]
                }
            }
            Op::WMean(w, a) => {
                st.win.push(w, t, vals[a]);
                let n = st.win.buf.len().max(1) as f64;
                st.win.values().sum::<f64>() / n
            }
            Op::WMax(w, a) => {
                st.win.push(w, t, vals[a]);
                st.win.values().fold(f64::NEG_INFINITY, nan_max)
            }
            Op::WMin(w, a) => {
                st.win.push(w, t, vals[a]);
                st.win.values().fold(f64::INFINITY, nan_min)
            }
        };
        vals[i] = v;
    }
    vals.last().copied().unwrap_or(f64::NAN)
}

/// min/max that propagate NaN (an undefined operand makes the result undefined).
fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.min(b)
    }
}

fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

fn render(segs: &[Seg], frame: &[f64], features: &[String], margin: f64, r: &Record) -> String {
    let mut s = String::new();
    for seg in segs {
        match seg {
            Seg::Lit(t) => s.push_str(t),
            Seg::Val(src, f) => {
                let v = match src {
                    Src::Slot(i) => frame[*i],
                    Src::Margin => margin,
                    Src::Step => f64::from(r.step),
                    Src::Episode => f64::from(r.episode),
                    Src::Time => r.time,
                    Src::Top => {
                        let top = frame[6] as usize;
                        s.push_str(features.get(top).map_or("?", String::as_str));
                        continue;
                    }
                    Src::Text(t) => {
                        s.push_str(t);
                        continue;
                    }
                };
                let integral = matches!(src, Src::Step | Src::Episode) && f.prec.is_none();
                let text = match (integral, f.exp, f.prec) {
                    (true, _, _) => format!("{v:.0}"),
                    (_, true, p) => format!("{v:.*e}", p.unwrap_or(2)),
                    (_, false, p) => format!("{v:.*}", p.unwrap_or(3)),
                };
                if f.plus && v >= 0.0 {
                    s.push('+');
                }
                s.push_str(&text);
            }
        }
    }
    s
}
