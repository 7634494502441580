//! One module per subcommand; [`run`] dispatches.

pub mod amortize;
pub mod bag;
pub mod eval;
pub mod explain;
pub mod launch;
pub mod monitor;
pub mod monitor_validate;
pub mod msgs;
pub mod onnx;
pub mod plot;
pub mod reproduce;
pub mod rollout;
pub mod security;
pub mod train;

use crate::cli::Command;

pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Rollout(a) => rollout::run(a),
        Command::Explain(a) => explain::run(a),
        Command::Amortize(a) => amortize::run(a),
        Command::Msgs(a) => msgs::run(a),
        Command::Launch(a) => launch::run(a),
        Command::LaunchGuard => launch::guard(),
        Command::Bag(a) => bag::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Train(a) => train::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Monitor(a) => monitor::run(a),
        Command::MonitorValidate(a) => monitor_validate::run(a),
        Command::ReproducePaper(a) => reproduce::run(a),
        Command::Security(a) => security::run(a),
        Command::ExportOnnx(a) => onnx::export(a),
        Command::ImportOnnx(a) => onnx::import(a),
    }
}
