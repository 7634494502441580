//! Seed inputs: real files of the repository (the committed bag and its rewrites with each
//! chunk compression, the shipped model, launch files, tracks, the logged states).

use rlshap_bag::{Bag, BagOptions, BagWriter, Compression};
use std::path::Path;

/// A seed bag: its MCAP bytes, `metadata.yaml` and file name.
#[derive(Debug, Clone)]
pub struct BagSeed {
    pub name: String,
    pub mcap: Vec<u8>,
    pub yaml: String,
    pub file_name: String,
}

/// The committed bag (`bags/paper_route`), rewritten with each chunk compression. With
/// `max_messages`, only the first messages are kept and chunks are small (4 KiB), which gives
/// many chunks in a small file: fast mutants that still exercise every record kind.
pub fn bag_seeds(scratch: &Path, max_messages: Option<usize>) -> anyhow::Result<Vec<BagSeed>> {
    let src = Bag::open(&crate::workspace_root().join("bags/paper_route"))?;
    let topics = src.topics()?;
    let mut out = Vec::new();
    for (name, compression) in [
        ("none", Compression::None),
        ("zstd", Compression::Zstd),
        ("lz4", Compression::Lz4),
    ] {
        let dir = scratch.join(format!("seed_{name}"));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = BagWriter::create(BagOptions {
            compression,
            chunk_size: if max_messages.is_some() {
                4096
            } else {
                768 * 1024
            },
            ..BagOptions::new(&dir)
        })?;
        for t in &topics {
            w.add_topic(t.spec.clone())?;
        }
        let mut n = 0usize;
        src.for_each_message(|m| {
            if max_messages.is_none_or(|max| n < max) {
                n += 1;
                w.write(m.topic, m.log_time, m.publish_time, m.data)?;
            }
            Ok(())
        })?;
        w.finish()?;
        let file_name = format!("seed_{name}_0.mcap");
        out.push(BagSeed {
            name: name.into(),
            mcap: std::fs::read(dir.join(&file_name))?,
            yaml: std::fs::read_to_string(dir.join("metadata.yaml"))?,
            file_name,
        });
    }
    Ok(out)
}

fn read(rel: &str) -> anyhow::Result<String> {
    Ok(std::fs::read_to_string(crate::workspace_root().join(rel))?)
}

/// The first lines of the paper route's logged states.
pub fn states_seed() -> anyhow::Result<String> {
    // The actor's seven inputs (the file's last column, energy_factor, is not one of them).
    Ok(read("models/paper_route_states.csv")?
        .lines()
        .take(40)
        .map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a))
        .collect::<Vec<_>>()
        .join("\n"))
}

pub fn track_seeds() -> anyhow::Result<Vec<String>> {
    [
        "core/sim/tests/data/ref3_deterministic_track.json",
        "core/sim/tests/data/ref1_stochastic_seed42_track.json",
    ]
    .iter()
    .map(|p| read(p))
    .collect()
}

pub fn launch_seeds() -> anyhow::Result<Vec<String>> {
    [
        "launch_configs/demo.launch.yaml",
        "launch_configs/paper.launch.yaml",
    ]
    .iter()
    .map(|p| read(p))
    .collect()
}

pub fn model_seed() -> anyhow::Result<Vec<u8>> {
    Ok(std::fs::read(
        crate::workspace_root().join("models/ddpg_longicontrol.safetensors"),
    )?)
}

/// The shipped actor's input columns (with the simulator's aliases, as `rlshap explain`).
pub fn state_columns() -> anyhow::Result<Vec<rlshap_shap::states::FeatureColumn>> {
    let m = rlshap_nn::ActorModel::from_bytes(&model_seed()?).map_err(anyhow::Error::msg)?;
    Ok(m.feature_names
        .iter()
        .map(|n| {
            let c = rlshap_shap::states::FeatureColumn::new(n.clone());
            match rlshap_sim::Feature::from_name(n) {
                Some(f) => c.with_alias(f.name()).with_alias(f.csv_name()),
                None => c,
            }
        })
        .collect())
}
