//! The command-line flags every node has.

use crate::qos::QosArgs;
use crate::topics::Topics;

/// Topic namespace, this-machine-only discovery and QoS: flattened into each node's arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    /// Namespace of the suite's topics.
    #[arg(long, default_value = Topics::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// Discover nodes on this machine only, as ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (ROS 2's
    /// discovery variables ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS and the deprecated
    /// ROS_LOCALHOST_ONLY are honoured without it).
    #[arg(long)]
    pub loopback: bool,
    #[command(flatten)]
    pub qos: QosArgs,
}

impl NodeArgs {
    /// The suite's topic names under `--namespace`; a bad namespace is an error.
    pub fn topics(&self) -> anyhow::Result<Topics> {
        Ok(Topics::new(&self.namespace)?)
    }
}

/// Parses the command line as `P::parse()` does, except that a bad flag or value is one line
/// on stderr (`error: invalid value 'x' for '--flag <N>' [possible values: …]`) with exit code
/// 2; `--help` and `--version` print as usual.
pub fn parse_or_exit<P: clap::Parser>() -> P {
    match P::try_parse() {
        Ok(p) => p,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            eprintln!("{}", one_line(&e.to_string()));
            std::process::exit(2)
        }
    }
}

/// A clap error message on one line: the lines before its usage and help hints, joined.
fn one_line(message: &str) -> String {
    message
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Flags {
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        threads: u32,
    }

    #[test]
    fn clap_errors_become_one_line() {
        let e = Flags::try_parse_from(["x", "--threads", "0"]).unwrap_err();
        let line = one_line(&e.to_string());
        assert!(
            line.starts_with("error: invalid value '0' for '--threads <THREADS>'"),
            "{line}"
        );
        assert!(!line.contains('\n') && !line.contains("--help"), "{line}");
        let e = Flags::try_parse_from(["x"]).unwrap_err();
        assert!(one_line(&e.to_string()).contains("--threads <THREADS>"));
    }
}
