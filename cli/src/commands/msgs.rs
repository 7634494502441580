//! `rlshap msgs`: the embedded `.msg` definitions, their `ros2msg` schemas and RIHS01 hashes.

use crate::error::input;
use anyhow::Result;
use clap::Args;
use rlshap_msgs::registry::EMBEDDED;
use rlshap_msgs::{schema_text, type_hash};

#[derive(Debug, Args)]
pub struct MsgsArgs {
    /// Print the full ros2msg schema (with dependency sections) of this type.
    #[arg(long, value_name = "pkg/msg/Type")]
    pub schema: Option<String>,
    /// One JSON object per line: {"type", "hash", "schema"} for every type.
    #[arg(long, conflicts_with = "schema")]
    pub json: bool,
}

pub fn run(a: MsgsArgs) -> Result<()> {
    if let Some(t) = a.schema {
        let s = schema_text(&t).map_err(input)?;
        print!("{s}");
        return Ok(());
    }
    for (name, _) in EMBEDDED {
        let hash = type_hash(name)?;
        if a.json {
            let schema = schema_text(name)?;
            println!(
                "{}",
                serde_json::json!({"type": name, "hash": hash, "schema": schema})
            );
        } else {
            println!("{name:45} {hash}");
        }
    }
    Ok(())
}
