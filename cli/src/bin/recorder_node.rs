//! `recorder_node`: parses its flags and runs `rlshap_recorder_node::run` (thin main).

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: rlshap_recorder_node::Args = rlshap_node::args::parse_or_exit();
    rlshap_node::logging::init("recorder_node");
    let result = rlshap_node::shutdown::Shutdown::install()
        .map_err(anyhow::Error::from)
        .and_then(|sd| rlshap_recorder_node::run(args, sd));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "recorder_node: error: {}",
                rlshap_node::logging::error_line(&e)
            );
            ExitCode::FAILURE
        }
    }
}
