//! Loading the actor: from a file, or the shipped actor embedded in the binaries.

use anyhow::{anyhow, Result};
use rlshap_nn::model::{ActorModel, ModelError, ModelProblem};
use std::path::Path;

/// Name of the embedded default actor.
pub const EMBEDDED_NAME: &str = "ddpg_longicontrol.safetensors";
const EMBEDDED: &[u8] = include_bytes!("../../../models/ddpg_longicontrol.safetensors");
/// The embedded actor's amortized explainer (`rlshap amortize`, against its stored background).
pub const EMBEDDED_AMORTIZED: &[u8] =
    include_bytes!("../../../models/ddpg_longicontrol.amortized.safetensors");

/// The paper authors' actor (8 inputs, no background), shipped as data in `models/`.
pub fn paper_actor_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/paper_ddpg_actor.safetensors")
}

/// Loads `path` (safetensors or ONNX, by the file), or the embedded default actor (our trained DDPG actor) when `None`. Errors
/// name the file; every feature the model asks for must be one the simulator publishes.
pub fn load(path: Option<&Path>) -> Result<ActorModel> {
    match path {
        Some(p) => {
            // A `ModelError` (the file and the problem): the node binaries exit 2 on it.
            let m = rlshap_onnx::load_actor(p)?;
            crate::features::resolve(&m.feature_names).map_err(|e| ModelError {
                path: p.to_path_buf(),
                problem: ModelProblem::Invalid(e.to_string()),
            })?;
            Ok(m)
        }
        None => {
            ActorModel::from_bytes(EMBEDDED).map_err(|e| anyhow!("embedded {EMBEDDED_NAME}: {e}"))
        }
    }
}

/// [`load`] for a `--model` flag: absent or empty (a launch file's default) means the embedded
/// actor.
pub fn load_arg(arg: Option<&str>) -> Result<ActorModel> {
    load(arg.filter(|p| !p.is_empty()).map(Path::new))
}
