//! Loading the actor: from a file, or the shipped actor embedded in the binaries.

use anyhow::{anyhow, Result};
use rlshap_nn::model::ActorModel;
use std::path::Path;

/// Name of the embedded default actor.
pub const EMBEDDED_NAME: &str = "paper_ddpg_actor.safetensors";
const EMBEDDED: &[u8] = include_bytes!("../../../models/paper_ddpg_actor.safetensors");

/// Loads `path`, or the embedded default actor when `None`. Errors name the file.
pub fn load(path: Option<&Path>) -> Result<ActorModel> {
    match path {
        Some(p) => ActorModel::load(p).map_err(|e| anyhow!("{e}")),
        None => {
            ActorModel::from_bytes(EMBEDDED).map_err(|e| anyhow!("embedded {EMBEDDED_NAME}: {e}"))
        }
    }
}
