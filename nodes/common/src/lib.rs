//! Shared parts of the rlshap ROS 2 nodes: the DDS context (honouring `ROS_DOMAIN_ID` and ROS 2's
//! discovery settings), QoS options, topic names, typed publishers/subscriptions, a poll loop,
//! diagnostics, step-sequence checks, message joining by step, logging and shutdown.

pub mod args;
pub mod diag;
pub mod discovery;
pub mod explain;
pub mod features;
pub mod join;
pub mod logging;
pub mod model;
pub mod qos;
pub mod raw;
pub mod ros;
pub mod security;
pub mod seq;
pub mod shutdown;
pub mod topics;

pub use args::NodeArgs;
pub use join::{Joiner, StepKey};
pub use qos::QosArgs;
pub use ros::{RosNode, Sub, WaitSet};
pub use topics::Topics;
