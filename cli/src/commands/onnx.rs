//! `rlshap export-onnx` and `rlshap import-onnx`: the actor as an ONNX file for other tools,
//! and a dense ONNX actor as an rlshap safetensors file (see core/onnx).

use crate::error::input;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Actor model file (safetensors, or an ONNX file of dense layers).
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// ONNX file to write (atomically): opset 13, Gemm + Relu/Tanh per layer, input `obs`
    /// [batch, M] = the min-max normalized state, output `action` [batch, 1], the `rlshap.*`
    /// metadata and the background set.
    #[arg(value_name = "OUT.onnx")]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// ONNX actor: a chain of dense layers (Gemm or MatMul + Add, Relu, Tanh, elementwise
    /// Mul/Add) with the `rlshap.*` metadata or a sidecar `IN.onnx.json`.
    #[arg(value_name = "IN.onnx")]
    pub input: PathBuf,
    /// rlshap actor file to write (safetensors, atomically).
    #[arg(value_name = "OUT.safetensors")]
    pub out: PathBuf,
}

pub fn export(a: ExportArgs) -> Result<()> {
    let model = rlshap_onnx::load_actor(&a.model).map_err(input)?;
    rlshap_onnx::export(&model, &a.out).map_err(input)?;
    eprintln!(
        "{} ({} inputs, {} layers) written to {}",
        model.model_id(),
        model.n_inputs(),
        model.actor.layers.len(),
        a.out.display()
    );
    Ok(())
}

pub fn import(a: ImportArgs) -> Result<()> {
    let model = rlshap_onnx::import(&a.input, &a.out).map_err(input)?;
    eprintln!(
        "{} ({} inputs, {} layers) written to {}",
        model.model_id(),
        model.n_inputs(),
        model.actor.layers.len(),
        a.out.display()
    );
    Ok(())
}
