//! `rlshap launch`: runs a ROS 2 YAML launch file the way Jazzy's `ros2 launch` reads it, with
//! every child watched by a guard process (`rlshap launch-guard`, hidden) so that none outlives
//! the launch.

use crate::error::input;
use crate::io::read;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// A ROS 2 YAML launch file (see launch_configs/).
    pub file: PathBuf,
    /// Launch arguments as `name:=value` (as `ros2 launch` takes them).
    #[arg(value_name = "NAME:=VALUE")]
    pub overrides: Vec<String>,
    /// Print the command line of every process the file would start (`NAME: COMMAND`, words
    /// quoted for a POSIX shell), then exit.
    #[arg(long)]
    pub dry_run: bool,
}

pub fn run(a: LaunchArgs) -> Result<()> {
    let text = read(&a.file)?;
    let overrides = a
        .overrides
        .iter()
        .map(|o| {
            o.split_once(":=")
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .ok_or_else(|| input(format!("launch argument '{o}' must look like name:=value")))
        })
        .collect::<Result<Vec<_>>>()?;
    let file = rlshap_launch::parse(&text, &overrides)
        .map_err(|e| input(format!("{}: {e}", a.file.display())))?;
    if a.dry_run {
        for e in &file.executables {
            println!("{}: {}", e.name, e.command_line());
        }
        return Ok(());
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing the Ctrl-C handler")?;
    }
    let exe = std::env::current_exe().context("finding the rlshap executable")?;
    // The node executables are installed next to `rlshap`.
    let bin_dirs = exe.parent().map(PathBuf::from).into_iter().collect();
    let opts = rlshap_launch::RunOptions {
        bin_dirs,
        env: vec![("ROS_DISTRO".into(), "jazzy".into())],
        stop,
        guard: Some((exe, vec!["launch-guard".into()])),
    };
    let report = rlshap_launch::run(&file, &opts)?;
    for (name, code) in &report.exits {
        eprintln!(
            "[launch] {name}: {}",
            code.map_or("stopped by a signal".to_string(), |c| format!("exit {c}"))
        );
    }
    if report.failed {
        anyhow::bail!("a node failed");
    }
    Ok(())
}

/// `rlshap launch-guard`: see `rlshap_launch::guard`.
pub fn guard() -> Result<()> {
    match rlshap_launch::guard::main() {
        0 => Ok(()),
        _ => anyhow::bail!("the launch guard had to SIGKILL processes"),
    }
}
