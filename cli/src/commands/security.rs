//! `rlshap security`: SROS2 keystores and enclaves (`ros2 security create_keystore` /
//! `create_enclave` without a ROS install), permissions from a policy file.

use crate::error::input;
use anyhow::Result;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct SecurityArgs {
    #[command(subcommand)]
    pub command: SecurityCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum SecurityCommand {
    /// Create a keystore (CA, signed default governance) in SROS2's layout; with --policy also
    /// every enclave the policy lists.
    CreateKeystore {
        /// Keystore directory (created).
        dir: PathBuf,
        /// SROS2 policy file (e.g. launch_configs/security_policy.xml).
        #[arg(long)]
        policy: Option<PathBuf>,
        #[command(flatten)]
        domain: DomainArg,
    },
    /// Create an enclave (identity certificate and key, permissions signed by the permissions
    /// CA); its permissions from --policy, else allow-all as sros2.
    CreateEnclave {
        /// Keystore directory.
        dir: PathBuf,
        /// Enclave name, e.g. /longicontrol/policy_node.
        enclave: String,
        /// SROS2 policy file listing the enclave.
        #[arg(long)]
        policy: Option<PathBuf>,
        #[command(flatten)]
        domain: DomainArg,
    },
    /// List a keystore's enclaves.
    ListEnclaves {
        /// Keystore directory.
        dir: PathBuf,
    },
}

#[derive(Debug, clap::Args)]
pub struct DomainArg {
    /// Domain the governance and permissions grant (default: ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub domain_id: Option<u16>,
}

#[cfg(feature = "security")]
impl DomainArg {
    fn resolve(&self) -> Result<String> {
        match self.domain_id {
            Some(d) => Ok(d.to_string()),
            None => Ok(rlshap_node::ros::domain_id().map_err(input)?.to_string()),
        }
    }
}

#[cfg(feature = "security")]
pub fn run(a: SecurityArgs) -> Result<()> {
    use rlshap_security::keystore;
    use rlshap_security::policy::Policy;
    let load = |p: &Option<PathBuf>| -> Result<Option<Policy>> {
        p.as_ref()
            .map(|p| Policy::load(p).map_err(input))
            .transpose()
    };
    match a.command {
        SecurityCommand::CreateKeystore {
            dir,
            policy,
            domain,
        } => {
            let d = domain.resolve()?;
            let policy = load(&policy)?;
            keystore::create_keystore(&dir, &d).map_err(input)?;
            println!("keystore {} (domain {d})", dir.display());
            for e in policy.iter().flat_map(|p| &p.enclaves) {
                let out =
                    keystore::create_enclave(&dir, &e.path, policy.as_ref(), &d).map_err(input)?;
                println!("enclave {} -> {}", e.path, out.display());
            }
        }
        SecurityCommand::CreateEnclave {
            dir,
            enclave,
            policy,
            domain,
        } => {
            let d = domain.resolve()?;
            let policy = load(&policy)?;
            let out =
                keystore::create_enclave(&dir, &enclave, policy.as_ref(), &d).map_err(input)?;
            println!("enclave {enclave} -> {}", out.display());
        }
        SecurityCommand::ListEnclaves { dir } => {
            if !keystore::is_valid_keystore(&dir) {
                return Err(input(format!("{}: not a keystore", dir.display())));
            }
            for e in list(&dir.join("enclaves"), &dir.join("enclaves"))? {
                println!("{e}");
            }
        }
    }
    Ok(())
}

/// Enclave names under `root` (directories holding a key.pem), sorted.
#[cfg(feature = "security")]
fn list(root: &std::path::Path, dir: &std::path::Path) -> Result<Vec<String>> {
    let mut out = Vec::new();
    let rd = std::fs::read_dir(dir).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    for entry in rd.flatten() {
        let p = entry.path();
        if p.is_dir() && !p.is_symlink() {
            if p.join("key.pem").is_file() {
                let rel = p.strip_prefix(root).unwrap_or(&p);
                out.push(format!("/{}", rel.display()));
            }
            out.extend(list(root, &p)?);
        }
    }
    out.sort();
    Ok(out)
}

#[cfg(not(feature = "security"))]
pub fn run(_a: SecurityArgs) -> Result<()> {
    Err(input(
        "this rlshap has no DDS Security: rebuild with `cargo build --release -p rlshap --features security` \
         (needs OpenSSL's development files: libssl-dev, pkg-config)",
    ))
}
