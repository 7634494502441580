pub mod msgs;
pub mod rollout;

use crate::cli::Command;

pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Rollout(a) => rollout::run(a),
        Command::Msgs(a) => msgs::run(a),
    }
}
