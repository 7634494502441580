//! The command-line flags every node has.

use crate::qos::QosArgs;
use crate::topics::Topics;

/// Topic namespace, loopback-only DDS and QoS: flattened into each node's arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    /// Namespace of the suite's topics.
    #[arg(long, default_value = Topics::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// Keep DDS traffic on 127.0.0.1.
    #[arg(long)]
    pub loopback: bool,
    #[command(flatten)]
    pub qos: QosArgs,
}

impl NodeArgs {
    /// The suite's topic names under `--namespace`; a bad namespace is an error.
    pub fn topics(&self) -> anyhow::Result<Topics> {
        Topics::new(&self.namespace).map_err(anyhow::Error::msg)
    }
}
