//! ROS 2's security settings, resolved as rcl resolves them.
//!
//! - `ROS_SECURITY_ENABLE=true` (exactly) turns security on; anything else leaves it off.
//! - `ROS_SECURITY_STRATEGY=Enforce` refuses to start without a usable enclave; any other value
//!   (or none) is Permissive: a missing enclave means running without security, with a warning.
//! - The enclave is `ROS_SECURITY_ENCLAVE_OVERRIDE` if set, else the node's `--enclave`
//!   (default `/`); its directory is `$ROS_SECURITY_KEYSTORE/enclaves/<enclave>`.
//! - An enclave is usable when the six files a participant loads are there (the names of
//!   rmw_dds_common's security.cpp); whether they are valid (signatures, CA chain) the DDS
//!   layer decides when it builds the participant.

use crate::{validate_enclave_name, SecurityError};
use std::path::{Path, PathBuf};

/// The files a secured participant loads from its enclave directory.
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// What `ROS_SECURITY_STRATEGY` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    Enforce,
    Permissive,
}

/// The raw settings, from the environment or given.
#[derive(Debug, Clone, Default)]
pub struct SecurityEnv {
    pub enable: Option<String>,
    pub strategy: Option<String>,
    pub keystore: Option<String>,
    pub enclave_override: Option<String>,
}

/// The outcome for one node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Resolved {
    /// Security is not enabled (`ROS_SECURITY_ENABLE` is not `true`).
    Off,
    /// Load this enclave directory.
    Secure {
        enclave: String,
        dir: PathBuf,
        strategy: Strategy,
    },
    /// Permissive and no usable enclave: run without security (the caller warns with `reason`).
    Unsecured { reason: String },
}

impl SecurityEnv {
    /// Reads the four `ROS_SECURITY_*` variables.
    pub fn from_env() -> SecurityEnv {
        let get = |k: &str| std::env::var(k).ok();
        SecurityEnv {
            enable: get("ROS_SECURITY_ENABLE"),
            strategy: get("ROS_SECURITY_STRATEGY"),
            keystore: get("ROS_SECURITY_KEYSTORE"),
            enclave_override: get("ROS_SECURITY_ENCLAVE_OVERRIDE"),
        }
    }

    pub fn enabled(&self) -> bool {
        self.enable.as_deref() == Some("true")
    }

    pub fn strategy(&self) -> Strategy {
        if self.strategy.as_deref() == Some("Enforce") {
            Strategy::Enforce
        } else {
            Strategy::Permissive
        }
    }

    /// Resolves the enclave for a node whose `--enclave` is `cli_enclave` (None: `/`).
    pub fn resolve(&self, cli_enclave: Option<&str>) -> Result<Resolved, SecurityError> {
        if !self.enabled() {
            return Ok(Resolved::Off);
        }
        let strategy = self.strategy();
        let enclave = match self.enclave_override.as_deref() {
            Some(o) if !o.is_empty() => o.to_string(),
            _ => cli_enclave.unwrap_or("/").to_string(),
        };
        // A malformed name is an error whatever the strategy: it is a typo, not a missing file.
        validate_enclave_name(&enclave)?;
        let keystore = match self.keystore.as_deref() {
            Some(k) if !k.is_empty() => PathBuf::from(k),
            _ => {
                let problem = "ROS_SECURITY_KEYSTORE is not set".to_string();
                return match strategy {
                    Strategy::Enforce => Err(SecurityError::MissingEnclave {
                        enclave,
                        keystore: PathBuf::from("$ROS_SECURITY_KEYSTORE"),
                        problem,
                    }),
                    Strategy::Permissive => Ok(Resolved::Unsecured { reason: problem }),
                };
            }
        };
        let dir = enclave_dir(&keystore, &enclave);
        match check_enclave_dir(&dir) {
            Ok(()) => Ok(Resolved::Secure {
                enclave,
                dir,
                strategy,
            }),
            Err(problem) => match strategy {
                Strategy::Enforce => Err(SecurityError::MissingEnclave {
                    enclave,
                    keystore,
                    problem,
                }),
                Strategy::Permissive => Ok(Resolved::Unsecured {
                    reason: format!("enclave '{enclave}' in {}: {problem}", keystore.display()),
                }),
            },
        }
    }
}

/// `<keystore>/enclaves/<enclave without the leading '/'>`.
pub fn enclave_dir(keystore: &Path, enclave: &str) -> PathBuf {
    let mut d = keystore.join("enclaves");
    for part in enclave.split('/').filter(|p| !p.is_empty()) {
        d.push(part);
    }
    d
}

/// Every file of [`ENCLAVE_FILES`] is a readable regular file (symlinks followed).
fn check_enclave_dir(dir: &Path) -> Result<(), String> {
    if !dir.is_dir() {
        return Err(format!("no directory {}", dir.display()));
    }
    let missing: Vec<&str> = ENCLAVE_FILES
        .iter()
        .copied()
        .filter(|f| !dir.join(f).is_file())
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} lacks {} (a dangling symlink counts as missing)",
            dir.display(),
            missing.join(", ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(enable: &str, strategy: &str, keystore: &str) -> SecurityEnv {
        SecurityEnv {
            enable: Some(enable.into()),
            strategy: Some(strategy.into()),
            keystore: Some(keystore.into()),
            enclave_override: None,
        }
    }

    #[test]
    fn off_unless_exactly_true() {
        for v in ["", "1", "TRUE", "yes"] {
            assert_eq!(
                env(v, "Enforce", "/x").resolve(None).ok(),
                Some(Resolved::Off)
            );
        }
        assert_eq!(
            SecurityEnv::default().resolve(None).ok(),
            Some(Resolved::Off)
        );
    }

    #[test]
    fn enforce_refuses_missing_permissive_runs_unsecured() {
        let ks = tempfile::tempdir().expect("tempdir");
        let k = ks.path().to_str().expect("utf-8 path");
        let e = env("true", "Enforce", k).resolve(Some("/a/b"));
        let msg = e.expect_err("missing enclave must fail").to_string();
        assert!(
            msg.contains("enclave '/a/b'") && msg.contains("no directory"),
            "{msg}"
        );
        let p = env("true", "Permissive", k)
            .resolve(Some("/a/b"))
            .expect("permissive");
        assert!(matches!(p, Resolved::Unsecured { .. }));
        // No keystore variable at all.
        let mut e = env("true", "Enforce", "");
        e.keystore = None;
        assert!(e.resolve(None).is_err());
    }

    #[test]
    fn override_wins_and_files_are_checked() {
        let ks = tempfile::tempdir().expect("tempdir");
        let dir = enclave_dir(ks.path(), "/o/v");
        std::fs::create_dir_all(&dir).expect("mkdir");
        for f in &ENCLAVE_FILES[..5] {
            std::fs::write(dir.join(f), "x").expect("write");
        }
        let mut e = env("true", "Enforce", ks.path().to_str().expect("utf-8"));
        e.enclave_override = Some("/o/v".into());
        let msg = e
            .resolve(Some("/cli"))
            .expect_err("one file missing")
            .to_string();
        assert!(msg.contains("permissions.p7s"), "{msg}");
        std::fs::write(dir.join("permissions.p7s"), "x").expect("write");
        match e.resolve(Some("/cli")).expect("complete") {
            Resolved::Secure {
                enclave, dir: d, ..
            } => {
                assert_eq!(enclave, "/o/v");
                assert_eq!(d, dir);
            }
            other => panic!("{other:?}"),
        }
        assert!(env("true", "Enforce", "/x")
            .resolve(Some("bad name"))
            .is_err());
    }
}
