//! DDS Security artefacts as SROS2 makes them, and ROS 2's security settings.
//!
//! - [`env`]: `ROS_SECURITY_ENABLE`, `ROS_SECURITY_STRATEGY`, `ROS_SECURITY_KEYSTORE`,
//!   `ROS_SECURITY_ENCLAVE_OVERRIDE` and a node's `--enclave`, resolved as rcl does it into
//!   the enclave directory a participant loads (or a reason to refuse to start).
//! - [`policy`]: SROS2 policy files (`<policy version="0.2.0">`, enclaves → profiles →
//!   topics/services/actions with ALLOW/DENY).
//! - [`permissions`] and [`governance`]: the DDS permissions and governance XML documents that
//!   `ros2 security` writes (the same templates' output).
//! - [`keystore`] (feature `pki`): `create_keystore` / `create_enclave` in SROS2's layout,
//!   ECDSA P-256 certificates and S/MIME-signed `.p7s` documents, with OpenSSL.
//!
//! No ROS or DDS types: the nodes hand the resolved directory to RustDDS.

pub mod env;
pub mod governance;
#[cfg(feature = "pki")]
pub mod keystore;
pub mod permissions;
pub mod policy;

use std::path::PathBuf;

/// Everything that can go wrong with security configuration; each names the file or variable.
#[derive(Debug, thiserror::Error)]
pub enum SecurityError {
    #[error("{var}='{value}': {problem}")]
    Variable {
        var: &'static str,
        value: String,
        problem: String,
    },
    #[error("enclave name '{name}' is invalid: {problem}")]
    EnclaveName { name: String, problem: String },
    #[error(
        "SECURITY ERROR: enclave '{enclave}' not usable in keystore {keystore}: {problem} \
         (ROS_SECURITY_STRATEGY=Enforce; create it with `rlshap security create-enclave \
         {keystore} {enclave}`)"
    )]
    MissingEnclave {
        enclave: String,
        keystore: PathBuf,
        problem: String,
    },
    #[error("{path}: {problem}")]
    File { path: PathBuf, problem: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Xml {
        path: PathBuf,
        #[source]
        source: roxmltree::Error,
    },
    #[cfg(feature = "pki")]
    #[error("{what}: {source}")]
    Crypto {
        what: String,
        #[source]
        source: openssl::error::ErrorStack,
    },
}

/// Validates an enclave name as ROS 2 does (a fully qualified namespace: `/` or `/a/b_c`).
pub fn validate_enclave_name(name: &str) -> Result<(), SecurityError> {
    let bad = |problem: &str| SecurityError::EnclaveName {
        name: name.to_string(),
        problem: problem.to_string(),
    };
    if name.is_empty() {
        return Err(bad("it is empty"));
    }
    if !name.starts_with('/') {
        return Err(bad("it must start with '/'"));
    }
    if name == "/" {
        return Ok(());
    }
    if name.ends_with('/') {
        return Err(bad("it must not end with '/'"));
    }
    if name.len() > 255 {
        return Err(bad("it is longer than 255 characters"));
    }
    for token in name[1..].split('/') {
        if token.is_empty() {
            return Err(bad("it contains '//'"));
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("only letters, digits, '_' and '/' are allowed"));
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(bad("a name part must not start with a digit"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enclave_names_as_ros2_validates_namespaces() {
        for ok in ["/", "/longicontrol/sim_node", "/a", "/a_1/b"] {
            assert!(validate_enclave_name(ok).is_ok(), "{ok}");
        }
        for bad in ["", "a", "/a/", "//a", "/a//b", "/1a", "/a-b", "/a b"] {
            assert!(validate_enclave_name(bad).is_err(), "{bad}");
        }
    }
}
