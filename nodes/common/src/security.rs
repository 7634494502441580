//! DDS Security for the nodes (SROS2 keystores): ROS 2's `ROS_SECURITY_*` variables and the
//! node's `--enclave`, resolved by [`rlshap_security::env`], applied to the participant
//! builder (RustDDS's builtin plugins: PKI-DH authentication, signed governance and
//! permissions, AES-GCM-GMAC). Security off (no `ROS_SECURITY_ENABLE=true`) changes nothing.
//!
//! A node refuses to start (exit 2, [`is_security_error`]) when `ROS_SECURITY_STRATEGY=Enforce`
//! and its enclave is missing or incomplete, when the enclave's files are invalid (the DDS
//! layer rejects a bad signature, CA chain or document), and when this build has no DDS Security
//! (the `security` feature) but Enforce asks for it. Permissive with no usable enclave runs
//! without security and says so at WARN.

use anyhow::Result;
use rlshap_security::env::{Resolved, SecurityEnv, Strategy};
use ros2_client::dds::rustdds::DomainParticipantBuilder;

/// A security configuration problem the node cannot start with (exit 2: bad input).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SecurityStartError(pub String);

/// Whether `e` is a security configuration error (the node's exit code 2).
pub fn is_security_error(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<SecurityStartError>().is_some()
            || c.downcast_ref::<rlshap_security::SecurityError>().is_some()
    })
}

/// Whether this build can secure participants.
pub const AVAILABLE: bool = cfg!(feature = "security");

/// What a node runs with, for its startup line.
#[derive(Debug, Clone)]
pub enum Applied {
    Off,
    Secure { enclave: String, strategy: Strategy },
    Unsecured,
}

impl std::fmt::Display for Applied {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Applied::Off => f.write_str("off"),
            Applied::Unsecured => f.write_str("off (Permissive, no usable enclave)"),
            Applied::Secure { enclave, strategy } => write!(f, "enclave {enclave} ({strategy:?})"),
        }
    }
}

/// Resolves the node's security settings from the environment and `enclave` (`--enclave`) and
/// applies them to `builder`.
pub fn apply(
    builder: DomainParticipantBuilder,
    enclave: Option<&str>,
) -> Result<(DomainParticipantBuilder, Applied)> {
    apply_env(builder, &SecurityEnv::from_env(), enclave)
}

/// [`apply`] with explicit settings.
pub fn apply_env(
    builder: DomainParticipantBuilder,
    env: &SecurityEnv,
    enclave: Option<&str>,
) -> Result<(DomainParticipantBuilder, Applied)> {
    match env.resolve(enclave)? {
        Resolved::Off => Ok((builder, Applied::Off)),
        Resolved::Unsecured { reason } => {
            tracing::warn!(
                "ROS_SECURITY_ENABLE=true but running WITHOUT DDS Security \
                 (ROS_SECURITY_STRATEGY is Permissive): {reason}"
            );
            Ok((builder, Applied::Unsecured))
        }
        Resolved::Secure {
            enclave,
            dir,
            strategy,
        } => secure(builder, enclave, dir, strategy),
    }
}

#[cfg(feature = "security")]
fn secure(
    builder: DomainParticipantBuilder,
    enclave: String,
    dir: std::path::PathBuf,
    strategy: Strategy,
) -> Result<(DomainParticipantBuilder, Applied)> {
    use ros2_client::dds::rustdds::DomainParticipantSecurityConfigFiles as Files;
    // sros2 writes unencrypted keys; an empty password reads them.
    let files = Files::with_ros_default_names(&dir, String::new());
    tracing::debug!(enclave, dir = %dir.display(), "DDS Security enabled");
    Ok((
        builder.builtin_security(files),
        Applied::Secure { enclave, strategy },
    ))
}

#[cfg(not(feature = "security"))]
fn secure(
    builder: DomainParticipantBuilder,
    enclave: String,
    _dir: std::path::PathBuf,
    strategy: Strategy,
) -> Result<(DomainParticipantBuilder, Applied)> {
    let why = format!(
        "ROS_SECURITY_ENABLE=true (enclave {enclave}) but this build has no DDS Security: \
         rebuild with `cargo build --release -p rlshap --features security`"
    );
    match strategy {
        Strategy::Enforce => Err(SecurityStartError(why).into()),
        Strategy::Permissive => {
            tracing::warn!("{why}; running WITHOUT DDS Security (Permissive)");
            Ok((builder, Applied::Unsecured))
        }
    }
}
