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
    /// DDS Security enclave of this node (ROS 2's `--enclave`; default `/`), used when
    /// ROS_SECURITY_ENABLE=true: `$ROS_SECURITY_KEYSTORE/enclaves/<enclave>`.
    /// ROS_SECURITY_ENCLAVE_OVERRIDE wins over it; ROS_SECURITY_STRATEGY=Enforce refuses to
    /// start without it.
    #[arg(long, value_name = "ENCLAVE")]
    pub enclave: Option<String>,
    #[command(flatten)]
    pub qos: QosArgs,
}

impl NodeArgs {
    /// The suite's topic names under `--namespace`; a bad namespace is an error.
    pub fn topics(&self) -> anyhow::Result<Topics> {
        Topics::new(&self.namespace).map_err(anyhow::Error::msg)
    }
}
