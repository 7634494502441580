//! The `rlshap` command line (clap derive): global flags and the subcommands.

use clap::{Parser, Subcommand};

/// rlshap: drive the LongiControl vehicle with a trained RL policy and explain every action
/// with SHAP values.
#[derive(Debug, Parser)]
#[command(name = "rlshap", version, about, long_about = None)]
pub struct Args {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the simulator open loop with given actions and write the trajectory as CSV.
    Rollout(crate::commands::rollout::RolloutArgs),
    /// Explain the actor's action in every state of a CSV with SHAP values.
    Explain(crate::commands::explain::ExplainArgs),
    /// Build the amortized explainer of an actor: a small network trained on exact SHAP
    /// values of the states it visits on seeded random tracks, checked on held-out tracks.
    Amortize(crate::commands::amortize::AmortizeArgs),
    /// Run a ROS 2 YAML launch file without ROS (spawn the nodes, prefix their logs, stop cleanly).
    Launch(crate::commands::launch::LaunchArgs),
    /// Internal: the watcher `rlshap launch` starts so that no child outlives it.
    #[command(hide = true)]
    LaunchGuard,
    /// Inspect, check and recover rosbag2 MCAP bags.
    Bag(crate::commands::bag::BagArgs),
    /// Draw a bag's RL-SHAP figures (course, RL-SHAP diagram, single-state breakdown) and
    /// print per-feature SHAP statistics.
    Plot(crate::commands::plot::PlotArgs),
    /// Show the suite's ROS 2 message types: names, RIHS01 hashes, ros2msg schemas.
    Msgs(crate::commands::msgs::MsgsArgs),
    /// Train a DDPG agent on random tracks and write the actor model file.
    Train(crate::commands::train::TrainArgs),
    /// Evaluate an actor model file (the original protocol or a fixed route).
    Eval(crate::commands::eval::EvalArgs),
    /// Check a recorded bag's explanations against expert rules (the explanation monitor):
    /// events, per-rule summary; exit 1 when an ERROR rule fired.
    Monitor(crate::commands::monitor::MonitorArgs),
    /// Validate the monitor's rules offline: actors broken on purpose must fire their rules on
    /// the paper route, and every rule's false-alarm rate for the actor over random tracks.
    MonitorValidate(crate::commands::monitor_validate::ValidateArgs),
    /// Reproduce the paper's Figures 4 and 5 with its own agent: drive the paper route,
    /// explain every logged state with deep and exact SHAP, print the Figure-4 table.
    ReproducePaper(crate::commands::reproduce::ReproduceArgs),
    /// DDS Security (SROS2): create keystores and enclaves, permissions from a policy file.
    Security(crate::commands::security::SecurityArgs),
    /// Write an actor (safetensors) as an ONNX file for other tools.
    ExportOnnx(crate::commands::onnx::ExportArgs),
    /// Convert an ONNX actor made of dense layers into an rlshap safetensors actor.
    ImportOnnx(crate::commands::onnx::ImportArgs),
}

impl Command {
    /// The subcommand's name, for messages.
    pub fn describe(&self) -> &'static str {
        match self {
            Command::Rollout(_) => "rollout",
            Command::Explain(_) => "explain",
            Command::Amortize(_) => "amortize",
            Command::Launch(_) => "launch",
            Command::LaunchGuard => "launch-guard",
            Command::Bag(_) => "bag",
            Command::Plot(_) => "plot",
            Command::Msgs(_) => "msgs",
            Command::Train(_) => "train",
            Command::Eval(_) => "eval",
            Command::Monitor(_) => "monitor",
            Command::MonitorValidate(_) => "monitor-validate",
            Command::ReproducePaper(_) => "reproduce-paper",
            Command::Security(_) => "security",
            Command::ExportOnnx(_) => "export-onnx",
            Command::ImportOnnx(_) => "import-onnx",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_rollout_and_rejects_unknown_flags() {
        assert!(Args::try_parse_from([
            "rlshap",
            "rollout",
            "--preset",
            "paper",
            "--constant",
            "0.5"
        ])
        .is_ok());
        assert!(
            Args::try_parse_from(["rlshap", "rollout", "--preset", "paper", "--bogus"]).is_err()
        );
        // Track sources are exclusive.
        assert!(Args::try_parse_from([
            "rlshap",
            "rollout",
            "--preset",
            "paper",
            "--seed",
            "1",
            "--constant",
            "0"
        ])
        .is_err());
        // An action source is required.
        assert!(Args::try_parse_from(["rlshap", "rollout", "--preset", "paper"]).is_err());
    }
}
