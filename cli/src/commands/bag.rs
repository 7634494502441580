use crate::error::input;
use anyhow::Result;
use clap::{Args, Subcommand};
use rlshap_bag::{check, recover, Bag};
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
}

pub fn run(a: BagArgs) -> Result<()> {
    match a.command {
        BagCommand::Info { bag } => {
            let b = Bag::open(&bag).map_err(input)?;
            let topics = b.topics().map_err(input)?;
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
                println!(
                    "Compression:       {}",
                    if m.compression.is_empty() {
                        "none"
                    } else {
                        &m.compression
                    }
                );
            }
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
                return Err(input(format!(
                    "{}: {} messages do not decode against their schema",
                    bag.display(),
                    r.messages - r.decoded
                )));
            }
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
