//! The Rust side of the `longicontrol_msgs` ROS 2 interface package (`msgs/msg/*.msg`) and of
//! the standard messages the suite uses.
//!
//! - [`types`]: serde structs, field for field as the `.msg` files (CDR-compatible);
//! - [`registry`]: the embedded `.msg` texts, parsed by [`idl`];
//! - [`schema_text`]: the `ros2msg` schema with dependency sections, as rosbag2 writes into MCAP;
//! - [`type_hash`]: the REP-2011 `RIHS01_` type hash;
//! - [`cdr`]: CDR encoding of the structs and a schema-driven decoder for any registered type.
//!
//! ```
//! use rlshap_msgs::{type_hash, RosMsg, VehicleState};
//! assert_eq!(VehicleState::TYPE_NAME, "longicontrol_msgs/msg/VehicleState");
//! assert!(type_hash(VehicleState::TYPE_NAME).unwrap().starts_with("RIHS01_"));
//! ```

pub mod cdr;
pub mod idl;
pub mod registry;
pub mod types;

mod hash;
mod schema;

pub use hash::type_hash;
pub use schema::schema_text;
pub use types::*;

/// A message type with a ROS 2 name.
pub trait RosMsg: serde::Serialize + serde::de::DeserializeOwned + Clone + std::fmt::Debug {
    /// Full ROS 2 type name, `pkg/msg/Name`.
    const TYPE_NAME: &'static str;

    /// `(package, name)`, as ros2-client's `MessageTypeName::new` takes them.
    fn package_and_name() -> (&'static str, &'static str) {
        let (pkg, rest) = Self::TYPE_NAME
            .split_once('/')
            .unwrap_or(("", Self::TYPE_NAME));
        (pkg, rest.rsplit('/').next().unwrap_or(rest))
    }
}

/// Errors of this crate.
#[derive(Debug, thiserror::Error, Clone)]
pub enum MsgError {
    #[error("{type_name}: line {line}: {message}")]
    Parse {
        type_name: String,
        line: usize,
        message: String,
    },
    #[error("unknown message type '{0}'")]
    UnknownType(String),
    /// A payload the schema-driven decoder rejects (header, lengths, UTF-8, nesting).
    #[error("CDR: {0}")]
    Cdr(String),
    /// The serde CDR encoder or decoder failed (shared, so that the error stays `Clone`).
    #[error("CDR: {0}")]
    Serde(#[source] std::sync::Arc<cdr_encoding::Error>),
}
