//! The parts of an ONNX `ModelProto` the loader reads itself: the one graph input and output,
//! constant tensors (initializers and `Constant` nodes) and node attributes. Tensors stored
//! outside the file (`data_location = EXTERNAL`) are refused: a model file must not make the
//! loader read other files.

use tract_onnx::pb;

/// ONNX `TensorProto.DataType` values used here.
pub const FLOAT: i32 = 1;
pub const DOUBLE: i32 = 11;
/// Largest element count of one constant tensor read (64 M values).
const MAX_ELEMS: u64 = 1 << 26;

/// A constant tensor as f64 values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Const {
    pub dims: Vec<usize>,
    pub values: Vec<f64>,
}

/// One dimension of the graph input.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dim {
    Fixed(usize),
    /// A named or unnamed free dimension.
    Free(String),
}

impl std::fmt::Display for Dim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dim::Fixed(n) => write!(f, "{n}"),
            Dim::Free(s) if s.is_empty() => f.write_str("?"),
            Dim::Free(s) => f.write_str(s),
        }
    }
}

/// Formats a shape like `[batch, 7]`.
pub fn shape_text(dims: &[Dim]) -> String {
    let d: Vec<String> = dims.iter().map(Dim::to_string).collect();
    format!("[{}]", d.join(", "))
}

/// Reads a tensor's values (FLOAT or DOUBLE, inline data).
pub fn tensor(t: &pb::TensorProto) -> Result<Const, String> {
    let name = if t.name.is_empty() {
        "a constant".to_string()
    } else {
        format!("tensor '{}'", t.name)
    };
    if t.data_location == Some(1) || !t.external_data.is_empty() {
        return Err(format!(
            "{name} is stored in an external file; rlshap reads only self-contained ONNX files (save with all tensors inside)"
        ));
    }
    let mut n: u64 = 1;
    let mut dims = Vec::with_capacity(t.dims.len());
    for &d in &t.dims {
        if d < 0 {
            return Err(format!("{name} has a negative dimension {d}"));
        }
        n = n.saturating_mul(d as u64);
        dims.push(d as usize);
    }
    if n > MAX_ELEMS {
        return Err(format!("{name} has {n} elements, more than {MAX_ELEMS}"));
    }
    let n = n as usize;
    let values: Vec<f64> = match t.data_type {
        FLOAT if !t.raw_data.is_empty() => t
            .raw_data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
            .collect(),
        FLOAT => t.float_data.iter().map(|&v| v as f64).collect(),
        DOUBLE if !t.raw_data.is_empty() => t
            .raw_data
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect(),
        DOUBLE => t.double_data.clone(),
        dt => {
            return Err(format!(
                "{name} has data type {dt}; dense layers need float (1) or double (11)"
            ))
        }
    };
    let width = if t.data_type == FLOAT { 4 } else { 8 };
    if values.len() != n || (!t.raw_data.is_empty() && t.raw_data.len() != n * width) {
        return Err(format!(
            "{name} has {} values for its shape {:?}",
            values.len(),
            dims
        ));
    }
    Ok(Const { dims, values })
}

/// The shape and element type of a graph input or output.
pub fn value_shape(v: &pb::ValueInfoProto) -> (Option<i32>, Option<Vec<Dim>>) {
    use pb::tensor_shape_proto::dimension::Value as D;
    use pb::type_proto::Value as T;
    let Some(T::TensorType(t)) = v.r#type.as_ref().and_then(|t| t.value.as_ref()) else {
        return (None, None);
    };
    let dims = t.shape.as_ref().map(|s| {
        s.dim
            .iter()
            .map(|d| match &d.value {
                Some(D::DimValue(n)) if *n >= 0 => Dim::Fixed(*n as usize),
                Some(D::DimValue(n)) => Dim::Free(n.to_string()),
                Some(D::DimParam(p)) => Dim::Free(p.clone()),
                None => Dim::Free(String::new()),
            })
            .collect()
    });
    (Some(t.elem_type), dims)
}

/// Attribute lookups of a node.
pub fn attr<'a>(node: &'a pb::NodeProto, name: &str) -> Option<&'a pb::AttributeProto> {
    node.attribute.iter().find(|a| a.name == name)
}

pub fn attr_i(node: &pb::NodeProto, name: &str, default: i64) -> i64 {
    attr(node, name).map_or(default, |a| a.i)
}

pub fn attr_f(node: &pb::NodeProto, name: &str, default: f32) -> f32 {
    attr(node, name).map_or(default, |a| a.f)
}

/// How a node is named in messages: `node 'fc1' (Gemm)`, or its first output if unnamed.
pub fn node_label(node: &pb::NodeProto) -> String {
    let name = if !node.name.is_empty() {
        node.name.clone()
    } else {
        node.output.first().cloned().unwrap_or_default()
    };
    format!("node '{name}' ({})", node.op_type)
}

/// The one real graph input (inputs that are also initializers are constants) and the one
/// output, or the problem.
pub fn io(g: &pb::GraphProto) -> Result<(&pb::ValueInfoProto, &pb::ValueInfoProto), String> {
    let inits: std::collections::HashSet<&str> =
        g.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs: Vec<&pb::ValueInfoProto> = g
        .input
        .iter()
        .filter(|i| !inits.contains(i.name.as_str()))
        .collect();
    if inputs.len() != 1 {
        let names: Vec<&str> = inputs.iter().map(|i| i.name.as_str()).collect();
        return Err(format!(
            "the graph has {} inputs ({}); an rlshap actor takes one input, the state [N, M] or [M]",
            inputs.len(),
            names.join(", ")
        ));
    }
    if g.output.len() != 1 {
        let names: Vec<&str> = g.output.iter().map(|i| i.name.as_str()).collect();
        return Err(format!(
            "the graph has {} outputs ({}); an rlshap actor has one output, the normalized action",
            g.output.len(),
            names.join(", ")
        ));
    }
    Ok((inputs[0], &g.output[0]))
}
