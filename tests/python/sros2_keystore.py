"""A keystore made the way `ros2 security create_keystore` and `create_enclave` make it, with the
same `cryptography` calls (sros2's recipe, written out here; no ROS install):

- one self-signed ECDSA P-256 CA, CN=sros2CA, 10 years, BasicConstraints(ca, path_length=1)
  critical, SHA-256; public/ca.cert.pem and private/ca.key.pem (PKCS#8, unencrypted), with the
  identity_ca/permissions_ca names as symlinks to them;
- enclaves/governance.xml (sros2's default governance, the domain filled in) and its S/MIME
  signature governance.p7s (PKCS7SignatureBuilder, Text + DetachedSignature, SHA-256);
- per enclave: cert.pem (CN=<enclave>, signed by the CA, BasicConstraints(ca=False)), key.pem,
  relative symlinks to the CA certificates and the governance, and permissions.xml/.p7s as sros2's
  permissions.xsl renders its default allow-all policy (or the topics given), with the
  certificate's validity and the ros_discovery_info rule.

Usage: sros2_keystore.py KEYSTORE DOMAIN ENCLAVE[=pub1,pub2:sub1,sub2] ...
(without '=', the enclave gets sros2's allow-all permissions)."""

import datetime
import os
import pathlib
import sys

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.serialization import pkcs7

GOVERNANCE = """<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
    <domain_access_rules>
        <domain_rule>
            <domains>
              <id>{domain}</id>
            </domains>
            <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
            <enable_join_access_control>true</enable_join_access_control>
            <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
            <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
            <rtps_protection_kind>SIGN</rtps_protection_kind>
            <topic_access_rules>
                <topic_rule>
                    <topic_expression>*</topic_expression>
                    <enable_discovery_protection>true</enable_discovery_protection>
                    <enable_liveliness_protection>true</enable_liveliness_protection>
                    <enable_read_access_control>true</enable_read_access_control>
                    <enable_write_access_control>true</enable_write_access_control>
                    <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
                    <data_protection_kind>ENCRYPT</data_protection_kind>
                </topic_rule>
            </topic_access_rules>
        </domain_rule>
    </domain_access_rules>
</dds>
"""

# sros2's default policy (/* for topics, services and actions, everything allowed), as
# permissions.xsl maps it onto DDS topic names.
ALLOW_ALL_PUBLISH = ["rq/*/_action/cancel_goalRequest", "rq/*/_action/get_resultRequest",
                     "rq/*/_action/send_goalRequest", "rq/*Request", "rr/*/_action/cancel_goalReply",
                     "rr/*/_action/get_resultReply", "rr/*/_action/send_goalReply", "rr/*Reply",
                     "rt/*", "rt/*/_action/feedback", "rt/*/_action/status"]
ALLOW_ALL_SUBSCRIBE = ALLOW_ALL_PUBLISH


def build_key_and_cert(subject, ca=False, ca_key=None, issuer=None):
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    builder = (x509.CertificateBuilder()
               .issuer_name(issuer or subject)
               .serial_number(x509.random_serial_number())
               .not_valid_before(now)
               .not_valid_after(now + datetime.timedelta(days=3650))
               .public_key(key.public_key())
               .subject_name(subject)
               .add_extension(x509.BasicConstraints(ca=ca, path_length=1 if ca else None), critical=ca))
    return builder.sign(ca_key or key, hashes.SHA256()), key


def write_key(key, path):
    path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))


def sign(cert, key, content):
    return (pkcs7.PKCS7SignatureBuilder().set_data(content).add_signer(cert, key, hashes.SHA256())
            .sign(serialization.Encoding.SMIME, [pkcs7.PKCS7Options.Text, pkcs7.PKCS7Options.DetachedSignature]))


def symlink(src, dst):
    if dst.is_symlink() or dst.exists():
        dst.unlink()
    os.symlink(src, dst)


def create_keystore(ks, domain):
    for d in ("public", "private", "enclaves"):
        (ks / d).mkdir(parents=True, exist_ok=True)
    cert, key = build_key_and_cert(x509.Name([x509.NameAttribute(x509.oid.NameOID.COMMON_NAME, "sros2CA")]), ca=True)
    write_key(key, ks / "private/ca.key.pem")
    (ks / "public/ca.cert.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    for n in ("permissions_ca", "identity_ca"):
        symlink(pathlib.Path("ca.cert.pem"), ks / f"public/{n}.cert.pem")
        symlink(pathlib.Path("ca.key.pem"), ks / f"private/{n}.key.pem")
    gov = GOVERNANCE.format(domain=domain).encode()
    (ks / "enclaves/governance.xml").write_bytes(gov)
    (ks / "enclaves/governance.p7s").write_bytes(sign(cert, key, gov))


def topics_xml(kind, topics):
    if not topics:
        return ""
    inner = "".join(f"            <topic>{t}</topic>\n" for t in sorted(set(topics)))
    return f"        <{kind}>\n          <topics>\n{inner}          </topics>\n        </{kind}>\n"


def rule(domain, publish, subscribe):
    return (f"      <allow_rule>\n        <domains>\n          <id>{domain}</id>\n        </domains>\n"
            + topics_xml("publish", publish) + topics_xml("subscribe", subscribe) + "      </allow_rule>\n")


def create_enclave(ks, domain, name, publish=None, subscribe=None):
    d = ks / "enclaves" / name.lstrip("/")
    d.mkdir(parents=True, exist_ok=True)
    for f in ("identity_ca.cert.pem", "permissions_ca.cert.pem"):
        symlink(pathlib.Path(os.path.relpath(ks / "public" / f, d)), d / f)
    symlink(pathlib.Path(os.path.relpath(ks / "enclaves/governance.p7s", d)), d / "governance.p7s")
    ca_cert = x509.load_pem_x509_certificate((ks / "public/identity_ca.cert.pem").read_bytes())
    ca_key = serialization.load_pem_private_key((ks / "private/identity_ca.key.pem").read_bytes(), None)
    cert, key = build_key_and_cert(x509.Name([x509.NameAttribute(x509.oid.NameOID.COMMON_NAME, name)]),
                                   ca_key=ca_key, issuer=ca_cert.subject)
    write_key(key, d / "key.pem")
    (d / "cert.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    if publish is None:
        publish, subscribe = ALLOW_ALL_PUBLISH, ALLOW_ALL_SUBSCRIBE
    perms = ("<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" xsi:noNamespaceSchemaLocation="
             "\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd\">\n  <permissions>\n"
             f"    <grant name=\"{name}\">\n      <subject_name>CN={name}</subject_name>\n      <validity>\n"
             f"        <not_before>{cert.not_valid_before_utc.isoformat()}</not_before>\n"
             f"        <not_after>{cert.not_valid_after_utc.isoformat()}</not_after>\n      </validity>\n"
             + rule(domain, publish, subscribe)
             + rule(domain, ["ros_discovery_info"], ["ros_discovery_info"])
             + "      <default>DENY</default>\n    </grant>\n  </permissions>\n</dds>\n").encode()
    (d / "permissions.xml").write_bytes(perms)
    pca = x509.load_pem_x509_certificate((ks / "public/permissions_ca.cert.pem").read_bytes())
    pkey = serialization.load_pem_private_key((ks / "private/permissions_ca.key.pem").read_bytes(), None)
    (d / "permissions.p7s").write_bytes(sign(pca, pkey, perms))
    return d


def main():
    ks, domain = pathlib.Path(sys.argv[1]), sys.argv[2]
    create_keystore(ks, domain)
    for spec in sys.argv[3:]:
        if "=" in spec:
            name, lists = spec.split("=", 1)
            pub, sub = lists.split(":", 1)
            create_enclave(ks, domain, name, [t for t in pub.split(",") if t], [t for t in sub.split(",") if t])
        else:
            create_enclave(ks, domain, spec)


if __name__ == "__main__":
    main()
