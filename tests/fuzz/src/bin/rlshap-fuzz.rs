//! `rlshap-fuzz`: long fuzz runs, and the run through the real `rlshap` binaries.
//!
//! - `rlshap-fuzz run --bag-mutants 100000 --other-mutants 100000 [--seed S] [--save DIR]`:
//!   the in-process harness (the bounded test's, longer); crashing inputs are saved to DIR.
//! - `rlshap-fuzz bar --rlshap target/release/rlshap [--mutants 3000]`: mutants of the
//!   committed bag (all three chunk compressions) through `rlshap bag check|info|recover`, each
//!   with a 10 s timeout under a 4 GB address-space limit (RLIMIT_AS, inherited by the
//!   children); counts panics (exit 101), aborts (signals), timeouts and exit-2 errors that are
//!   not one line naming the file.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use rlshap_fuzz::{seeds, targets};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Debug, Parser)]
#[command(
    name = "rlshap-fuzz",
    about = "rlshap's fuzz harness (long runs, and the bar check through the rlshap binary)"
)]
struct Args {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// In-process run through the readers (bags, states CSV, track JSON, launch YAML, model).
    Run {
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value_t = 100_000)]
        bag_mutants: u64,
        /// Mutants of each other input kind.
        #[arg(long, default_value_t = 100_000)]
        other_mutants: u64,
        /// Mutate the full committed bag instead of its first 150 messages (slower).
        #[arg(long)]
        full_bags: bool,
        /// Save crashing inputs here.
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// Bag mutants through `rlshap bag check|info|recover` subprocesses.
    Bar {
        /// The rlshap binary.
        #[arg(long, default_value = "target/release/rlshap")]
        rlshap: PathBuf,
        #[arg(long, default_value_t = 3000)]
        mutants: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Seconds per command.
        #[arg(long, default_value_t = 10)]
        timeout: u64,
        /// Address-space limit in GiB (RLIMIT_AS).
        #[arg(long, default_value_t = 4)]
        as_gib: u64,
        /// Save failing inputs here.
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// Write a large valid bag (the committed bag's messages repeated with later timestamps)
    /// for memory measurements of `rlshap bag check`.
    BigBag {
        #[arg(long)]
        out: PathBuf,
        /// Approximate size in MiB.
        #[arg(long, default_value_t = 1024)]
        mib: u64,
        #[arg(long, value_parser = ["none", "zstd", "lz4"], default_value = "none")]
        compression: String,
    },
}

fn main() -> Result<()> {
    match Args::parse().command {
        Cmd::Run {
            seed,
            bag_mutants,
            other_mutants,
            full_bags,
            save,
        } => {
            let scratch = tempfile::tempdir()?;
            let t = Instant::now();
            let report = rlshap_fuzz::run::run(
                seed,
                bag_mutants,
                other_mutants,
                !full_bags,
                scratch.path(),
                save.as_deref(),
            )?;
            for (kind, tally) in &report.kinds {
                println!("{}", tally.summary(kind));
                for (id, what, msg) in &tally.crashes {
                    println!("  crash: {kind} mutant {id} ({what}): {msg}");
                }
            }
            println!("{:.1} s", t.elapsed().as_secs_f64());
            if report.crashes() > 0 {
                anyhow::bail!("{} crashes", report.crashes());
            }
            Ok(())
        }
        Cmd::Bar {
            rlshap,
            mutants,
            seed,
            timeout,
            as_gib,
            save,
        } => bar(
            &rlshap,
            mutants,
            seed,
            Duration::from_secs(timeout),
            as_gib,
            save.as_deref(),
        ),
        Cmd::BigBag {
            out,
            mib,
            compression,
        } => big_bag(&out, mib, &compression),
    }
}

fn big_bag(out: &Path, mib: u64, compression: &str) -> Result<()> {
    use rlshap_bag::{Bag, BagOptions, BagWriter, Compression};
    let src = Bag::open(&rlshap_fuzz::workspace_root().join("bags/paper_route"))?;
    let msgs = src.messages()?;
    let mut w = BagWriter::create(BagOptions {
        compression: match compression {
            "zstd" => Compression::Zstd,
            "lz4" => Compression::Lz4,
            _ => Compression::None,
        },
        ..BagOptions::new(out)
    })?;
    for t in src.topics()? {
        w.add_topic(t.spec)?;
    }
    let span = msgs.iter().map(|m| m.log_time).max().unwrap_or(0)
        - msgs.iter().map(|m| m.log_time).min().unwrap_or(0)
        + 100_000_000;
    let (mut bytes, mut round) = (0u64, 0u64);
    while bytes < mib << 20 {
        for m in &msgs {
            let dt = round * span;
            w.write(&m.topic, m.log_time + dt, m.publish_time + dt, &m.data)?;
            bytes += m.data.len() as u64 + 31;
        }
        round += 1;
    }
    let meta = w.finish()?;
    println!("{}: {} messages", out.display(), meta.message_count);
    Ok(())
}

#[derive(Debug, Default)]
struct Counts {
    ok: u64,
    exit2: u64,
    exit1: u64,
    panics: u64,
    aborts: u64,
    timeouts: u64,
    bad_messages: u64,
}

fn bar(
    rlshap: &Path,
    mutants: u64,
    seed: u64,
    timeout: Duration,
    as_gib: u64,
    save: Option<&Path>,
) -> Result<()> {
    use nix::sys::resource::{setrlimit, Resource};
    let limit = as_gib << 30;
    setrlimit(Resource::RLIMIT_AS, limit, limit).context("setting RLIMIT_AS")?;
    let rlshap = rlshap
        .canonicalize()
        .with_context(|| format!("{}: build it first", rlshap.display()))?;
    let scratch = tempfile::tempdir()?;
    let seeds = seeds::bag_seeds(scratch.path(), None)?;
    let mut counts: std::collections::BTreeMap<&str, Counts> = Default::default();
    let mut failures: Vec<String> = Vec::new();
    let t0 = Instant::now();
    for i in 0..mutants {
        let s = &seeds[(i % seeds.len() as u64) as usize];
        let id = seed.wrapping_mul(1_000_003).wrapping_add(i);
        let (path, what) =
            targets::write_bag_mutant(scratch.path(), &s.mcap, &s.yaml, &s.file_name, id)?;
        let rec_out = scratch.path().join("rec");
        let _ = std::fs::remove_dir_all(&rec_out);
        let mcap = if path.is_dir() {
            path.join(&s.file_name)
        } else {
            path.clone()
        };
        let cmds: [(&str, Vec<String>); 3] = [
            (
                "check",
                vec!["bag".into(), "check".into(), path.display().to_string()],
            ),
            (
                "info",
                vec!["bag".into(), "info".into(), path.display().to_string()],
            ),
            (
                "recover",
                vec![
                    "bag".into(),
                    "recover".into(),
                    mcap.display().to_string(),
                    "--out".into(),
                    rec_out.display().to_string(),
                ],
            ),
        ];
        for (name, argv) in cmds {
            let c = counts.entry(name).or_default();
            let err_file = scratch.path().join("stderr");
            let stderr = std::fs::File::create(&err_file)?;
            let start = Instant::now();
            let mut child = Command::new(&rlshap)
                .args(&argv)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(stderr)
                .spawn()
                .context("spawning rlshap")?;
            let status = loop {
                if let Some(st) = child.try_wait()? {
                    break Some(st);
                }
                if start.elapsed() > timeout {
                    let _ = child.kill();
                    let _ = child.wait();
                    break None;
                }
                std::thread::sleep(Duration::from_millis(2));
            };
            let err = std::fs::read_to_string(&err_file).unwrap_or_default();
            let problem = match status {
                None => {
                    c.timeouts += 1;
                    Some("timeout".to_string())
                }
                Some(st) => match (st.code(), st.signal()) {
                    (Some(0), _) => {
                        c.ok += 1;
                        None
                    }
                    (Some(2), _) => {
                        c.exit2 += 1;
                        let lines: Vec<&str> = err.lines().collect();
                        let target = if name == "recover" { &mcap } else { &path };
                        let names_file = lines.first().is_some_and(|l| {
                            l.starts_with("error: ")
                                && (l.contains(&target.display().to_string())
                                    || l.contains(&path.display().to_string()))
                        });
                        if lines.len() == 1 && names_file {
                            None
                        } else {
                            c.bad_messages += 1;
                            Some(format!(
                                "exit 2 without a one-line error naming the file: {err:?}"
                            ))
                        }
                    }
                    (Some(101), _) => {
                        c.panics += 1;
                        Some(format!("panic: {}", err.trim()))
                    }
                    (Some(1), _) => {
                        c.exit1 += 1;
                        None
                    }
                    (Some(code), _) => Some(format!("exit {code}: {}", err.trim())),
                    (None, sig) => {
                        c.aborts += 1;
                        Some(format!("signal {sig:?}: {}", err.trim()))
                    }
                },
            };
            if let Some(p) = problem {
                failures.push(format!("mutant {id} ({} {what}) {name}: {p}", s.name));
                if let Some(dir) = save {
                    std::fs::create_dir_all(dir)?;
                    let _ = std::fs::write(
                        dir.join(format!("bar_{}_{id}.mcap", s.name)),
                        std::fs::read(&mcap).unwrap_or_default(),
                    );
                }
            }
        }
        if (i + 1) % 500 == 0 {
            eprintln!("{} mutants, {:.0} s", i + 1, t0.elapsed().as_secs_f64());
        }
    }
    println!(
        "{mutants} mutants (seed {seed}) of bags/paper_route (none/zstd/lz4 chunks), {:.0} s, timeout {} s, RLIMIT_AS {as_gib} GiB",
        t0.elapsed().as_secs_f64(),
        timeout.as_secs()
    );
    for (name, c) in &counts {
        println!(
            "rlshap bag {name:8}: exit 0 {:5}, exit 2 {:5} (bad message {}), exit 1 {}, panics {}, aborts {}, timeouts {}",
            c.ok, c.exit2, c.bad_messages, c.exit1, c.panics, c.aborts, c.timeouts
        );
    }
    for f in failures.iter().take(30) {
        println!("  {f}");
    }
    if failures.is_empty() {
        Ok(())
    } else {
        anyhow::bail!("{} failures", failures.len())
    }
}
