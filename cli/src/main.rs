//! `rlshap`: the project's command line. Each subcommand lives in `commands/`.

mod bagread;
mod cli;
mod commands;
mod error;
mod io;

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: cli::Args = rlshap_node::args::parse_or_exit();
    init_tracing(args.verbose);
    // Last line of defence: a panic left in a third-party parser becomes a one-line error
    // (exit 2: it was the input) instead of a backtrace and exit 101. The readers themselves
    // validate their input; this only catches what they missed.
    let panicked = error::install_panic_hook();
    let what = args.command.describe();
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| commands::run(args.command))) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {}", rlshap_node::logging::error_line(&e));
            ExitCode::from(error::exit_code(&e))
        }
        Err(_) => {
            let msg = error::panic_message(&panicked);
            // `rlshap bag info X | head`: a closed stdout is not an input problem.
            if msg.contains("failed printing to stdout") {
                return ExitCode::from(1);
            }
            eprintln!(
                "error: {what}: internal error on this input ({msg}); please report it with the file"
            );
            ExitCode::from(2)
        }
    }
}

fn init_tracing(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(rlshap_node::logging::colour())
        .init();
}
