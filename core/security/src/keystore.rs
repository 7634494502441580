//! Keystores and enclaves in SROS2's layout, made as `ros2 security create_keystore` and
//! `create_enclave` make them:
//!
//! ```text
//! KEYSTORE/public/ca.cert.pem            one self-signed ECDSA P-256 CA (CN=sros2CA, 10 years)
//! KEYSTORE/public/{identity,permissions}_ca.cert.pem   -> ca.cert.pem (symlinks)
//! KEYSTORE/private/ca.key.pem            its key (PKCS#8 PEM, unencrypted)
//! KEYSTORE/private/{identity,permissions}_ca.key.pem   -> ca.key.pem
//! KEYSTORE/enclaves/governance.{xml,p7s} the default governance, S/MIME-signed by the permissions CA
//! KEYSTORE/enclaves/<enclave>/cert.pem, key.pem            identity CN=<enclave>, signed by the identity CA
//! KEYSTORE/enclaves/<enclave>/{identity_ca.cert.pem,permissions_ca.cert.pem,governance.p7s} symlinks
//! KEYSTORE/enclaves/<enclave>/permissions.{xml,p7s}        from the policy (default: allow all)
//! ```

use crate::env::enclave_dir;
use crate::governance::default_governance;
use crate::permissions::permissions_xml;
use crate::policy::{EnclavePolicy, Policy};
use crate::{validate_enclave_name, SecurityError};
use openssl::asn1::Asn1Time;
use openssl::bn::{BigNum, MsbOption};
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::BasicConstraints;
use openssl::x509::{X509NameBuilder, X509};
use std::path::{Path, PathBuf};

const CA_COMMON_NAME: &str = "sros2CA";
const VALID_DAYS: i64 = 3650;

fn crypto(what: impl Into<String>) -> impl FnOnce(openssl::error::ErrorStack) -> SecurityError {
    let what = what.into();
    move |source| SecurityError::Crypto { what, source }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SecurityError + '_ {
    move |source| SecurityError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The keystore has both CAs and the signed governance (sros2's `is_valid_keystore`).
pub fn is_valid_keystore(ks: &Path) -> bool {
    ks.join("public/permissions_ca.cert.pem").is_file()
        && ks.join("public/identity_ca.cert.pem").is_file()
        && ks.join("private/permissions_ca.key.pem").is_file()
        && ks.join("private/identity_ca.key.pem").is_file()
        && ks.join("enclaves/governance.p7s").is_file()
}

/// Creates a keystore at `ks` for `domain_id`; an existing valid keystore is an error (as in
/// sros2), parts already there are kept.
pub fn create_keystore(ks: &Path, domain_id: &str) -> Result<(), SecurityError> {
    if is_valid_keystore(ks) {
        return Err(SecurityError::File {
            path: ks.to_path_buf(),
            problem: "a keystore already exists here".into(),
        });
    }
    for d in ["", "public", "private", "enclaves"] {
        let p = ks.join(d);
        std::fs::create_dir_all(&p).map_err(io(&p))?;
    }
    let public = ks.join("public");
    let private = ks.join("private");
    let required = [
        public.join("permissions_ca.cert.pem"),
        private.join("permissions_ca.key.pem"),
        public.join("identity_ca.cert.pem"),
        private.join("identity_ca.key.pem"),
    ];
    if !required.iter().all(|p| p.is_file()) {
        let key = new_key()?;
        let name = common_name(CA_COMMON_NAME)?;
        let cert = build_cert(&name, &key, &name, &key, true, now_unix())?;
        write_private(&private.join("ca.key.pem"), &pem_key(&key)?)?;
        write(
            &public.join("ca.cert.pem"),
            &cert.to_pem().map_err(crypto("CA certificate"))?,
        )?;
        for f in ["permissions_ca.cert.pem", "identity_ca.cert.pem"] {
            symlink("ca.cert.pem", &public.join(f))?;
        }
        for f in ["permissions_ca.key.pem", "identity_ca.key.pem"] {
            symlink("ca.key.pem", &private.join(f))?;
        }
    }
    let gov = ks.join("enclaves/governance.xml");
    if !gov.is_file() {
        write(&gov, default_governance(domain_id).as_bytes())?;
    }
    let signed = ks.join("enclaves/governance.p7s");
    if !signed.is_file() {
        sign_file(ks, &gov, &signed)?;
    }
    Ok(())
}

/// Creates (or completes) enclave `name` in keystore `ks`: identity certificate and key, the
/// CA and governance symlinks, and permissions from `policy`'s entry for `name` (sros2's
/// allow-all default without a policy). Returns the enclave directory.
pub fn create_enclave(
    ks: &Path,
    name: &str,
    policy: Option<&Policy>,
    domain_id: &str,
) -> Result<PathBuf, SecurityError> {
    if !is_valid_keystore(ks) {
        return Err(SecurityError::File {
            path: ks.to_path_buf(),
            problem: "not a keystore (create it with `rlshap security create-keystore`)".into(),
        });
    }
    validate_enclave_name(name)?;
    let default;
    let entry: &EnclavePolicy = match policy {
        Some(p) => p.enclave(name).ok_or_else(|| SecurityError::File {
            path: PathBuf::from("policy"),
            problem: format!("the policy has no enclave '{name}'"),
        })?,
        None => {
            default = Policy::allow_all(name);
            &default.enclaves[0]
        }
    };
    let dir = enclave_dir(ks, name);
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    for f in ["identity_ca.cert.pem", "permissions_ca.cert.pem"] {
        symlink(relative(&ks.join("public").join(f), &dir), &dir.join(f))?;
    }
    symlink(
        relative(&ks.join("enclaves/governance.p7s"), &dir),
        &dir.join("governance.p7s"),
    )?;
    let cert_path = dir.join("cert.pem");
    let key_path = dir.join("key.pem");
    if !cert_path.is_file() || !key_path.is_file() {
        let ca_cert = load_cert(&ks.join("public/identity_ca.cert.pem"))?;
        let ca_key = load_key(&ks.join("private/identity_ca.key.pem"))?;
        let key = new_key()?;
        let subject = common_name(name)?;
        let cert = build_cert(
            &subject,
            &key,
            ca_cert.subject_name(),
            &ca_key,
            false,
            now_unix(),
        )?;
        write_private(&key_path, &pem_key(&key)?)?;
        write(
            &cert_path,
            &cert.to_pem().map_err(crypto("identity certificate"))?,
        )?;
    }
    let cert = load_cert(&cert_path)?;
    let (nb, na) = (unix_of(cert.not_before())?, unix_of(cert.not_after())?);
    let perm = dir.join("permissions.xml");
    write(
        &perm,
        permissions_xml(entry, domain_id, &iso8601(nb), &iso8601(na)).as_bytes(),
    )?;
    sign_file(ks, &perm, &dir.join("permissions.p7s"))?;
    Ok(dir)
}

/// S/MIME-signs `input` with the keystore's permissions CA into `output` (detached, text/plain:
/// openssl's `smime -sign -text`, what sros2 writes).
pub fn sign_file(ks: &Path, input: &Path, output: &Path) -> Result<(), SecurityError> {
    let cert = load_cert(&ks.join("public/permissions_ca.cert.pem"))?;
    let key = load_key(&ks.join("private/permissions_ca.key.pem"))?;
    let content = std::fs::read(input).map_err(io(input))?;
    write(output, &smime_sign(&cert, &key, &content)?)
}

/// Detached S/MIME signature of `content` (PKCS#7 with the text/plain MIME header).
pub fn smime_sign(
    cert: &X509,
    key: &PKey<Private>,
    content: &[u8],
) -> Result<Vec<u8>, SecurityError> {
    let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
    let certs = Stack::new().map_err(crypto("certificate stack"))?;
    let p7 = Pkcs7::sign(cert, key, &certs, content, flags).map_err(crypto("signing"))?;
    p7.to_smime(content, flags)
        .map_err(crypto("writing S/MIME"))
}

fn new_key() -> Result<PKey<Private>, SecurityError> {
    // DDS Security 9.3.1: prime256v1.
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1).map_err(crypto("P-256 group"))?;
    let ec = EcKey::generate(&group).map_err(crypto("generating a P-256 key"))?;
    PKey::from_ec_key(ec).map_err(crypto("P-256 key"))
}

fn common_name(cn: &str) -> Result<openssl::x509::X509Name, SecurityError> {
    let mut b = X509NameBuilder::new().map_err(crypto("X.509 name"))?;
    b.append_entry_by_nid(Nid::COMMONNAME, cn)
        .map_err(crypto(format!("CN={cn}")))?;
    Ok(b.build())
}

fn build_cert(
    subject: &openssl::x509::X509NameRef,
    key: &PKey<Private>,
    issuer: &openssl::x509::X509NameRef,
    issuer_key: &PKey<Private>,
    ca: bool,
    now: i64,
) -> Result<X509, SecurityError> {
    let c = crypto("building a certificate");
    let mut b = X509::builder().map_err(crypto("certificate builder"))?;
    let step = || -> Result<X509, openssl::error::ErrorStack> {
        b.set_version(2)?;
        let mut serial = BigNum::new()?;
        serial.rand(159, MsbOption::MAYBE_ZERO, false)?;
        let serial = serial.to_asn1_integer()?;
        b.set_serial_number(&serial)?;
        b.set_subject_name(subject)?;
        b.set_issuer_name(issuer)?;
        b.set_pubkey(key)?;
        let not_before = Asn1Time::from_unix(now)?;
        let not_after = Asn1Time::from_unix(now + VALID_DAYS * 86_400)?;
        b.set_not_before(&not_before)?;
        b.set_not_after(&not_after)?;
        let bc = if ca {
            BasicConstraints::new().critical().ca().pathlen(1).build()?
        } else {
            BasicConstraints::new().build()?
        };
        b.append_extension(bc)?;
        b.sign(issuer_key, MessageDigest::sha256())?;
        Ok(b.build())
    };
    step().map_err(c)
}

fn pem_key(key: &PKey<Private>) -> Result<Vec<u8>, SecurityError> {
    key.private_key_to_pem_pkcs8()
        .map_err(crypto("writing a private key"))
}

fn load_cert(p: &Path) -> Result<X509, SecurityError> {
    let b = std::fs::read(p).map_err(io(p))?;
    X509::from_pem(&b).map_err(crypto(format!("{}: not a PEM certificate", p.display())))
}

fn load_key(p: &Path) -> Result<PKey<Private>, SecurityError> {
    let b = std::fs::read(p).map_err(io(p))?;
    PKey::private_key_from_pem(&b)
        .map_err(crypto(format!("{}: not a PEM private key", p.display())))
}

fn write(p: &Path, bytes: &[u8]) -> Result<(), SecurityError> {
    std::fs::write(p, bytes).map_err(io(p))
}

/// Private keys are readable by their owner only.
fn write_private(p: &Path, bytes: &[u8]) -> Result<(), SecurityError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(p)
        .map_err(io(p))?;
    f.write_all(bytes).map_err(io(p))
}

/// A relative symlink `dst -> src`, replacing a different existing one (sros2's create_symlink).
fn symlink(src: impl AsRef<Path>, dst: &Path) -> Result<(), SecurityError> {
    let src = src.as_ref();
    if let Ok(existing) = std::fs::read_link(dst) {
        if existing == src {
            return Ok(());
        }
    }
    if dst.symlink_metadata().is_ok() {
        std::fs::remove_file(dst).map_err(io(dst))?;
    }
    std::os::unix::fs::symlink(src, dst).map_err(io(dst))
}

/// `target` relative to directory `from` (both inside the keystore).
fn relative(target: &Path, from: &Path) -> PathBuf {
    let t: Vec<_> = target.components().collect();
    let f: Vec<_> = from.components().collect();
    let common = t.iter().zip(&f).take_while(|(a, b)| a == b).count();
    let mut r = PathBuf::new();
    for _ in common..f.len() {
        r.push("..");
    }
    for c in &t[common..] {
        r.push(c);
    }
    r
}

fn now_unix() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0)
}

fn unix_of(t: &openssl::asn1::Asn1TimeRef) -> Result<i64, SecurityError> {
    let epoch = Asn1Time::from_unix(0).map_err(crypto("epoch"))?;
    let d = epoch.diff(t).map_err(crypto("certificate validity"))?;
    Ok(i64::from(d.days) * 86_400 + i64::from(d.secs))
}

/// `YYYY-MM-DDTHH:MM:SS+00:00` (Python's `isoformat()` of an aware UTC datetime).
pub fn iso8601(unix: i64) -> String {
    let days = unix.div_euclid(86_400);
    let secs = unix.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}+00:00",
        secs / 3600,
        secs % 3600 / 60,
        secs % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_dates() {
        assert_eq!(iso8601(0), "1970-01-01T00:00:00+00:00");
        assert_eq!(iso8601(951_782_400), "2000-02-29T00:00:00+00:00");
        assert_eq!(iso8601(1_797_599_045), "2026-12-18T13:04:05+00:00");
    }

    #[test]
    fn keystore_and_enclave_in_sros2_layout() {
        let t = tempfile::tempdir().expect("tempdir");
        let ks = t.path().join("ks");
        create_keystore(&ks, "5").expect("keystore");
        assert!(is_valid_keystore(&ks));
        assert!(
            create_keystore(&ks, "5").is_err(),
            "an existing keystore is an error"
        );
        let dir = create_enclave(&ks, "/longicontrol/sim_node", None, "5").expect("enclave");
        for f in crate::env::ENCLAVE_FILES {
            assert!(dir.join(f).is_file(), "{f}");
        }
        assert_eq!(
            std::fs::read_link(dir.join("governance.p7s")).expect("symlink"),
            PathBuf::from("../../governance.p7s")
        );
        let cert = load_cert(&dir.join("cert.pem")).expect("cert");
        let ca = load_cert(&ks.join("public/ca.cert.pem")).expect("ca");
        assert!(cert
            .verify(&ca.public_key().expect("ca key"))
            .expect("verify"));
        let cn = cert
            .subject_name()
            .entries_by_nid(Nid::COMMONNAME)
            .next()
            .expect("cn");
        assert_eq!(
            cn.data().to_string().expect("utf-8"),
            "/longicontrol/sim_node"
        );
        // The signature verifies against the CA as a DDS implementation checks it.
        let p7s = std::fs::read(dir.join("permissions.p7s")).expect("p7s");
        let (p7, content) = Pkcs7::from_smime(&p7s).expect("smime");
        let mut store = openssl::x509::store::X509StoreBuilder::new().expect("store");
        store.add_cert(ca).expect("add");
        let store = store.build();
        let mut out = Vec::new();
        let certs = Stack::new().expect("stack");
        p7.verify(
            &certs,
            &store,
            content.as_deref(),
            Some(&mut out),
            Pkcs7Flags::TEXT,
        )
        .expect("signature verifies");
        assert!(String::from_utf8_lossy(&out).contains("CN=/longicontrol/sim_node"));
        assert!(create_enclave(&ks, "bad", None, "5").is_err());
    }
}
