//! `rlshap export-onnx` and `import-onnx`: a dense actor as an ONNX graph (opset 13: one
//! `Gemm` with `transB = 1` per layer, PyTorch's layout, then `Relu`/`Tanh`), input `obs`
//! `[batch, M]` taking the normalized state, output `action` `[batch, 1]`, the `rlshap.*`
//! metadata and the background; and back. Written with the ONNX protobuf types that
//! tract-onnx carries.

use crate::meta::{self, ActorMeta};
use crate::pb;
use prost::Message;
use rlshap_nn::model::{write_atomic, ModelError, ModelProblem};
use rlshap_nn::{Activation, ActorModel};
use std::path::Path;

/// The opset the exporter writes.
pub const OPSET: i64 = 13;
/// The ONNX IR version written (that of opset 13).
pub const IR_VERSION: i64 = 7;

/// Metadata entries not copied as plain properties (the exporter writes them as `rlshap.*`
/// or they describe the safetensors file).
const OWN: [&str; 5] = [
    "format",
    "architecture",
    "name",
    "feature_units",
    "onnx_producer",
];

fn value_info(name: &str, m: i64) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value as D, Dimension};
    let dim = |v: D| Dimension {
        denotation: String::new(),
        value: Some(v),
    };
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            denotation: String::new(),
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: crate::proto::FLOAT,
                shape: Some(pb::TensorShapeProto {
                    dim: vec![dim(D::DimParam("batch".into())), dim(D::DimValue(m))],
                }),
            })),
        }),
        doc_string: String::new(),
    }
}

fn tensor(name: &str, dims: &[usize], values: &[f32]) -> pb::TensorProto {
    pb::TensorProto {
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: crate::proto::FLOAT,
        name: name.into(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

fn node(op: &str, name: &str, inputs: &[&str], output: &str) -> pb::NodeProto {
    pb::NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        name: name.into(),
        op_type: op.into(),
        ..Default::default()
    }
}

/// The ONNX file's bytes for a dense actor.
pub fn to_onnx_bytes(model: &ActorModel) -> Result<Vec<u8>, String> {
    model.validate().map_err(|e| e.to_string())?;
    if let Some(g) = model.graph() {
        return Err(format!(
            "the actor is an ONNX graph that is not a chain of dense layers ({})",
            g.not_dense()
        ));
    }
    let m = model.n_inputs();
    let mut nodes = Vec::new();
    let mut inits = Vec::new();
    let mut cur = "obs".to_string();
    let n = model.actor.layers.len();
    for (i, l) in model.actor.layers.iter().enumerate() {
        let stem = format!("l{}", i + 1);
        let (w, b) = (format!("{stem}.weight"), format!("{stem}.bias"));
        // nalgebra's column-major [out, in] is the row-major [in, out]; PyTorch wants [out, in].
        inits.push(tensor(
            &w,
            &[l.n_out(), l.n_in()],
            l.weight.transpose().as_slice(),
        ));
        inits.push(tensor(&b, &[l.n_out()], l.bias.as_slice()));
        let last = i + 1 == n;
        let act = match l.activation {
            Activation::Relu => Some("Relu"),
            Activation::Tanh => Some("Tanh"),
            Activation::Identity => None,
        };
        let z = if last && act.is_none() {
            "action".to_string()
        } else {
            format!("{stem}.z")
        };
        let mut g = node("Gemm", &format!("{stem}.gemm"), &[&cur, &w, &b], &z);
        g.attribute.push(pb::AttributeProto {
            name: "transB".into(),
            r#type: 2, // INT
            i: 1,
            ..Default::default()
        });
        nodes.push(g);
        cur = z;
        if let Some(op) = act {
            let a = if last {
                "action".to_string()
            } else {
                format!("{stem}.a")
            };
            nodes.push(node(
                op,
                &format!("{stem}.{}", op.to_lowercase()),
                &[&cur],
                &a,
            ));
            cur = a;
        }
    }
    let units: Option<Vec<String>> = model
        .metadata
        .get("feature_units")
        .map(|s| serde_json::from_str(s))
        .transpose()
        .map_err(|e| format!("metadata 'feature_units' is not a JSON array of strings: {e}"))?;
    let meta = ActorMeta {
        feature_names: model.feature_names.clone(),
        feature_units: units,
        input_min: model.input_min.clone(),
        input_max: model.input_max.clone(),
        input_normalized: true,
        background: model
            .background
            .as_ref()
            .map(|b| (b.states.clone(), b.weights.clone())),
        name: model.metadata.get("name").cloned(),
        other: model
            .metadata
            .iter()
            .filter(|(k, _)| !OWN.contains(&k.as_str()) && !k.starts_with(meta::PREFIX))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
    };
    let proto = pb::ModelProto {
        ir_version: IR_VERSION,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        producer_name: "rlshap".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: format!(
            "rlshap actor {}: input 'obs' = the min-max normalized state, output 'action' in [-1, 1]",
            model.model_id()
        ),
        graph: Some(pb::GraphProto {
            node: nodes,
            name: "rlshap_actor".into(),
            initializer: inits,
            input: vec![value_info("obs", m as i64)],
            output: vec![value_info("action", 1)],
            ..Default::default()
        }),
        metadata_props: meta::to_props(&meta)
            .into_iter()
            .map(|(key, value)| pb::StringStringEntryProto { key, value })
            .collect(),
        ..Default::default()
    };
    Ok(proto.encode_to_vec())
}

/// Writes `model` (dense layers) to `out` as ONNX, atomically.
pub fn export(model: &ActorModel, out: &Path) -> Result<(), ModelError> {
    let e = |p: ModelProblem| ModelError {
        path: out.to_path_buf(),
        problem: p,
    };
    let bytes = to_onnx_bytes(model).map_err(|p| e(ModelProblem::Invalid(p)))?;
    write_atomic(out, &bytes).map_err(|w| e(ModelProblem::Write(w)))
}

/// Reads a dense ONNX actor and writes it as an rlshap safetensors actor.
pub fn import(input: &Path, out: &Path) -> Result<ActorModel, ModelError> {
    let mut model = crate::load_onnx(input)?;
    if let Some(g) = model.graph() {
        return Err(ModelError {
            path: input.to_path_buf(),
            problem: ModelProblem::Invalid(format!(
                "not a chain of dense layers ({}); only dense actors convert to safetensors",
                g.not_dense()
            )),
        });
    }
    model.onnx = None;
    model.metadata.remove("format");
    model.save(out)?;
    Ok(model)
}
