//! Recognizes a graph that is a chain of dense layers and extracts its layers.
//!
//! Accepted nodes, each consuming the previous node's output and otherwise only constants:
//! `Gemm` (any `alpha`, `beta`, `transB`; `transA = 0`), `MatMul` with a constant right
//! operand, `Add`/`Sub`/`Mul`/`Div` with a constant (a bias, or the elementwise action
//! scaling `tanh(..) * scale + bias` that CleanRL and SB3 write), `Relu`, `Tanh`, and the
//! no-ops `Identity`, `Dropout` (inference) and `Flatten` of a `[N, W]` value. Anything else is
//! reported as the first node that is not part of a dense chain.

use crate::proto::{self, attr_f, attr_i, node_label, Const};
use rlshap_nn::Activation;
use std::collections::HashMap;
use tract_onnx::pb;

/// A dense layer in f64, `weight` row-major `[n_out, n_in]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    pub n_in: usize,
    pub n_out: usize,
    pub weight: Vec<f64>,
    pub bias: Vec<f64>,
    pub activation: Activation,
}

impl Dense {
    fn diagonal(width: usize, scale: &[f64], shift: &[f64]) -> Dense {
        let mut weight = vec![0.0; width * width];
        for (i, s) in scale.iter().enumerate().take(width) {
            weight[i * width + i] = *s;
        }
        Dense {
            n_in: width,
            n_out: width,
            weight,
            bias: shift.to_vec(),
            activation: Activation::Identity,
        }
    }

    /// `self` followed by `next` (self's activation must be the identity).
    fn then(&self, next: &Dense) -> Dense {
        let (n_in, mid, n_out) = (self.n_in, self.n_out, next.n_out);
        let mut weight = vec![0.0; n_out * n_in];
        let mut bias = next.bias.clone();
        for (o, bo) in bias.iter_mut().enumerate() {
            for (k, bk) in self.bias.iter().enumerate() {
                let w = next.weight[o * mid + k];
                if w == 0.0 {
                    continue;
                }
                *bo += w * bk;
                for i in 0..n_in {
                    weight[o * n_in + i] += w * self.weight[k * n_in + i];
                }
            }
        }
        Dense {
            n_in,
            n_out,
            weight,
            bias,
            activation: next.activation,
        }
    }
}

/// Why a graph is not a dense chain: the first node that does not fit, and how.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotDense(pub String);

/// Extracts the dense layers of `g` whose input (the state) has `width` features. Consecutive
/// affine maps are merged, so a chain written as Gemm/Relu/Gemm/Relu/Gemm/Tanh gives exactly
/// three layers. `Err(NotDense)` when the graph is something else; the caller then evaluates
/// it with tract.
pub fn extract(g: &pb::GraphProto, input: &str, width: usize) -> Result<Vec<Dense>, NotDense> {
    let mut consts: HashMap<&str, Const> = HashMap::new();
    for t in &g.initializer {
        if let Ok(c) = proto::tensor(t) {
            consts.insert(t.name.as_str(), c);
        }
    }
    let mut layers: Vec<Dense> = Vec::new();
    let mut cur = input.to_string();
    let mut cur_width = width;
    // `true` when the last layer's output is still pre-activation (an affine map may fold in).
    let mut open = false;
    for node in &g.node {
        let label = node_label(node);
        let nd = |why: &str| NotDense(format!("{label} {why}"));
        if node.op_type == "Constant" && node.domain.is_empty() {
            let t = proto::attr(node, "value")
                .and_then(|a| a.t.as_ref())
                .ok_or_else(|| nd("has no tensor 'value'"))?;
            let c = proto::tensor(t).map_err(|e| nd(&e))?;
            let out = node.output.first().ok_or_else(|| nd("has no output"))?;
            consts.insert(out.as_str(), c);
            continue;
        }
        if !node.domain.is_empty() && node.domain != "ai.onnx" {
            return Err(nd(&format!(
                "is from the operator domain '{}'",
                node.domain
            )));
        }
        let vars: Vec<(usize, &String)> = node
            .input
            .iter()
            .enumerate()
            .filter(|(_, i)| !i.is_empty() && !consts.contains_key(i.as_str()))
            .collect();
        if vars.len() != 1 || *vars[0].1 != cur {
            return Err(nd(
                "does not take the previous layer's output as its only variable input (the graph branches or merges)",
            ));
        }
        let pos = vars[0].0;
        let konst = |i: usize| node.input.get(i).and_then(|n| consts.get(n.as_str()));
        let other = || {
            node.input
                .iter()
                .enumerate()
                .find(|(i, n)| *i != pos && !n.is_empty())
                .and_then(|(_, n)| consts.get(n.as_str()))
        };
        let new_layer = match node.op_type.as_str() {
            "Gemm" => {
                if pos != 0 || attr_i(node, "transA", 0) != 0 {
                    return Err(nd("multiplies the state from the right or transposes it"));
                }
                let b = konst(1).ok_or_else(|| nd("has no constant weight"))?;
                let (alpha, beta) = (
                    attr_f(node, "alpha", 1.0) as f64,
                    attr_f(node, "beta", 1.0) as f64,
                );
                let trans_b = attr_i(node, "transB", 0) != 0;
                let mut d = matmul_layer(b, trans_b, cur_width).map_err(|e| nd(&e))?;
                for w in &mut d.weight {
                    *w *= alpha;
                }
                if let Some(c) = konst(2) {
                    let c = broadcast(c, d.n_out).map_err(|e| nd(&format!("bias: {e}")))?;
                    for (b, c) in d.bias.iter_mut().zip(c) {
                        *b = beta * c;
                    }
                }
                Some(d)
            }
            "MatMul" => {
                if pos != 0 {
                    return Err(nd("multiplies the state from the right"));
                }
                let b = konst(1).ok_or_else(|| nd("has no constant weight"))?;
                Some(matmul_layer(b, false, cur_width).map_err(|e| nd(&e))?)
            }
            op @ ("Add" | "Sub" | "Mul" | "Div") => {
                let c = other().ok_or_else(|| nd("has no constant operand"))?;
                let c = broadcast(c, cur_width).map_err(|e| nd(&e))?;
                let (scale, shift): (Vec<f64>, Vec<f64>) = match (op, pos) {
                    ("Add", _) => (vec![1.0; cur_width], c),
                    ("Sub", 0) => (vec![1.0; cur_width], c.iter().map(|v| -v).collect()),
                    ("Sub", _) => (vec![-1.0; cur_width], c),
                    ("Mul", _) => (c, vec![0.0; cur_width]),
                    ("Div", 0) => {
                        if c.contains(&0.0) {
                            return Err(nd("divides by zero"));
                        }
                        (c.iter().map(|v| 1.0 / v).collect(), vec![0.0; cur_width])
                    }
                    _ => return Err(nd("divides by the state")),
                };
                Some(Dense::diagonal(cur_width, &scale, &shift))
            }
            act @ ("Relu" | "Tanh") => {
                let a = if act == "Relu" {
                    Activation::Relu
                } else {
                    Activation::Tanh
                };
                if !open {
                    // An activation right after another (or on the input): an identity layer.
                    let one = vec![1.0; cur_width];
                    let zero = vec![0.0; cur_width];
                    layers.push(Dense::diagonal(cur_width, &one, &zero));
                }
                if let Some(l) = layers.last_mut() {
                    l.activation = a;
                }
                open = false;
                None
            }
            "Identity" | "Dropout" => None,
            "Flatten" => {
                if attr_i(node, "axis", 1) != 1 {
                    return Err(nd("flattens other than axis 1"));
                }
                None
            }
            _ => {
                return Err(nd(
                    "is not a dense layer, Relu, Tanh or an elementwise affine map",
                ))
            }
        };
        if let Some(d) = new_layer {
            cur_width = d.n_out;
            match layers.last_mut() {
                Some(last) if open => *last = last.then(&d),
                _ => layers.push(d),
            }
            open = true;
        }
        cur = node
            .output
            .first()
            .cloned()
            .ok_or_else(|| nd("has no output"))?;
    }
    let out = g.output.first().map(|o| o.name.as_str()).unwrap_or("");
    if cur != out {
        return Err(NotDense(format!(
            "the graph output '{out}' is not the end of the chain of dense layers"
        )));
    }
    if layers.is_empty() {
        return Err(NotDense("the graph has no dense layer".into()));
    }
    // Merge an identity-activation layer into the next one (a diagonal scaling before a Gemm).
    let mut merged: Vec<Dense> = Vec::with_capacity(layers.len());
    for l in layers {
        match merged.last_mut() {
            Some(prev) if prev.activation == Activation::Identity => *prev = prev.then(&l),
            _ => merged.push(l),
        }
    }
    Ok(merged)
}

/// The layer `x · B` (or `x · Bᵀ` when `trans`) for a 2-D constant `B`.
fn matmul_layer(b: &Const, trans: bool, width: usize) -> Result<Dense, String> {
    if b.dims.len() != 2 {
        return Err(format!(
            "has a weight of shape {:?}, expected 2 dimensions",
            b.dims
        ));
    }
    let (rows, cols) = (b.dims[0], b.dims[1]);
    let (n_in, n_out) = if trans { (cols, rows) } else { (rows, cols) };
    if n_in != width {
        return Err(format!(
            "has a weight of shape {:?} for an input of width {width}",
            b.dims
        ));
    }
    let weight = if trans {
        b.values.clone()
    } else {
        let mut w = vec![0.0; n_out * n_in];
        for i in 0..n_in {
            for o in 0..n_out {
                w[o * n_in + i] = b.values[i * n_out + o];
            }
        }
        w
    };
    Ok(Dense {
        n_in,
        n_out,
        weight,
        bias: vec![0.0; n_out],
        activation: Activation::Identity,
    })
}

/// A constant of one value, or of `width` values along its last axis (leading axes 1).
fn broadcast(c: &Const, width: usize) -> Result<Vec<f64>, String> {
    let n = c.values.len();
    let leading_ones = c.dims.iter().rev().skip(1).all(|&d| d == 1);
    if n == 1 {
        Ok(vec![c.values[0]; width])
    } else if n == width && leading_ones {
        Ok(c.values.clone())
    } else {
        Err(format!(
            "has a constant of shape {:?} for a value of width {width}",
            c.dims
        ))
    }
}
