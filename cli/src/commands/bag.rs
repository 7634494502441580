//! `rlshap bag info|check|recover|rewrite`: inspect, decode-check, recover and rewrite bags.

use crate::error::input;
use anyhow::Result;
use clap::{Args, Subcommand};
use rlshap_bag::{check, recover, rewrite, Bag, BagOptions, Compression};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct BagArgs {
    #[command(subcommand)]
    pub command: BagCommand,
}

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Topics, types, message counts and duration (like `ros2 bag info`).
    Info {
        /// Bag directory or .mcap file.
        bag: PathBuf,
    },
    /// Decode every message against the schema stored in the bag and report problems.
    Check { bag: PathBuf },
    /// Rebuild a valid bag (summary, indexes, metadata.yaml) from an MCAP file whose writer was
    /// killed, keeping every message of every complete chunk.
    Recover {
        /// The damaged .mcap file.
        mcap: PathBuf,
        /// Directory of the rebuilt bag [default: <file stem>_recovered next to it].
        #[arg(long, short)]
        out: Option<PathBuf>,
    },
    /// Copy a bag into a new one with other MCAP chunk compression or chunk size, keeping
    /// every payload and timestamp (chunk compression as rosbag2's MCAP storage plugin writes
    /// it: metadata.yaml's compression fields stay empty).
    Rewrite {
        /// Bag directory or .mcap file.
        bag: PathBuf,
        /// The new bag directory (must not exist).
        #[arg(long, short)]
        out: PathBuf,
        /// Chunk compression of the new bag.
        #[arg(long, value_enum, default_value_t = ChunkCompression::Zstd)]
        compression: ChunkCompression,
        /// Uncompressed chunk size in bytes (rosbag2's default 768 KiB).
        #[arg(long, default_value_t = 768 * 1024)]
        chunk_size: u64,
    },
}

/// MCAP chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ChunkCompression {
    None,
    Zstd,
    Lz4,
}

pub fn run(a: BagArgs) -> Result<()> {
    match a.command {
        BagCommand::Info { bag } => {
            let b = Bag::open(&bag).map_err(input)?;
            let summary = b.summary().map_err(input)?;
            let topics = summary.topics;
            let msgs: u64 = topics.iter().map(|t| t.count).sum();
            println!(
                "Files:             {}",
                b.files
                    .iter()
                    .map(|f| f.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            if let Some(m) = &b.metadata {
                println!("Duration:          {:.3}s", m.duration_ns as f64 / 1e9);
                println!(
                    "Start:             {:.3} (ns since epoch: {})",
                    m.starting_time_ns as f64 / 1e9,
                    m.starting_time_ns
                );
                if !m.compression.is_empty() {
                    println!(
                        "Compression:       {} ({}, rosbag2 compressor)",
                        m.compression, m.compression_mode
                    );
                }
            }
            let chunks: Vec<&str> = summary
                .chunk_compressions
                .iter()
                .map(|c| if c.is_empty() { "none" } else { c.as_str() })
                .collect();
            println!(
                "Chunk compression: {}",
                if chunks.is_empty() {
                    "none".to_string()
                } else {
                    chunks.join(", ")
                }
            );
            println!("Messages:          {msgs}");
            println!("Topic information:");
            for t in topics {
                println!(
                    "  Topic: {} | Type: {} | Count: {} | Serialization Format: cdr",
                    t.spec.name, t.spec.type_name, t.count
                );
            }
            Ok(())
        }
        BagCommand::Check { bag } => {
            let b = Bag::open(&bag).map_err(input)?;
            let r = check(&b).map_err(input)?;
            for (topic, n) in &r.per_topic {
                println!("{topic}: {n} messages");
            }
            for (topic, p) in &r.problems {
                println!("problem on {topic}: {p}");
            }
            println!("{} of {} messages decoded", r.decoded, r.messages);
            if r.decoded != r.messages {
                let first = r
                    .problems
                    .first()
                    .map(|(t, p)| format!(" (first: {t}: {p})"))
                    .unwrap_or_default();
                return Err(input(format!(
                    "{}: {} of {} messages do not decode against their schema{first}",
                    bag.display(),
                    r.messages - r.decoded,
                    r.messages
                )));
            }
            Ok(())
        }
        BagCommand::Rewrite {
            bag,
            out,
            compression,
            chunk_size,
        } => {
            let b = Bag::open(&bag).map_err(input)?;
            let compression = match compression {
                ChunkCompression::None => Compression::None,
                ChunkCompression::Zstd => Compression::Zstd,
                ChunkCompression::Lz4 => Compression::Lz4,
            };
            let meta = rewrite(
                &b,
                BagOptions {
                    compression,
                    chunk_size,
                    ..BagOptions::new(&out)
                },
            )
            .map_err(input)?;
            println!(
                "wrote {} messages to {} ({} chunks)",
                meta.message_count,
                out.display(),
                if compression.name().is_empty() {
                    "uncompressed"
                } else {
                    compression.name()
                }
            );
            Ok(())
        }
        BagCommand::Recover { mcap, out } => {
            let out = out.unwrap_or_else(|| {
                let stem = mcap
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_else(|| "bag".into());
                mcap.with_file_name(format!("{stem}_recovered"))
            });
            let r = recover(&mcap, &out).map_err(input)?;
            println!("recovered {} messages into {}", r.recovered, out.display());
            if let Some(why) = r.stopped_at {
                println!("the damaged tail was dropped ({why})");
            }
            Ok(())
        }
    }
}
