//! `explainer_node`: parses its flags and runs `rlshap_explainer_node::run` (thin main).

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: rlshap_explainer_node::Args = rlshap_node::args::parse_or_exit();
    rlshap_node::logging::init("explainer_node");
    let result = rlshap_node::shutdown::Shutdown::install()
        .map_err(anyhow::Error::from)
        .and_then(|sd| rlshap_explainer_node::run(args, sd));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "explainer_node: error: {}",
                rlshap_node::logging::error_line(&e)
            );
            // A missing, corrupt or wrong-shaped model file, or a missing or invalid
            // security enclave, is bad input.
            if e.downcast_ref::<rlshap_nn::ModelError>().is_some()
                || rlshap_node::security::is_security_error(&e)
            {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
