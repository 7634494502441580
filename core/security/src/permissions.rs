//! The DDS permissions document of one enclave, as sros2's `permissions.xsl` writes it: one
//! `<grant>` named after the enclave (its profiles merged), `CN=<enclave>` as subject, the
//! certificate's validity, a deny rule and an allow rule for the domain, the
//! `ros_discovery_info` topic every ROS 2 participant uses for its graph, and `DENY` by default.

use crate::policy::{EnclavePolicy, Qualifier};

/// Escapes text for XML content and attributes.
pub fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Permissions XML for `enclave` on `domain_id`, valid `not_before..not_after` (ISO 8601 with
/// offset, e.g. `2026-01-01T00:00:00+00:00`, as sros2 takes them from the certificate).
pub fn permissions_xml(
    enclave: &EnclavePolicy,
    domain_id: &str,
    not_before: &str,
    not_after: &str,
) -> String {
    let name = xml_escape(&enclave.path);
    let mut out = String::from(
        "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" \
         xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd\">\n  <permissions>\n",
    );
    out.push_str(&format!(
        "    <grant name=\"{name}\">\n      <subject_name>CN={name}</subject_name>\n      <validity>\n        <not_before>{}</not_before>\n        <not_after>{}</not_after>\n      </validity>\n",
        xml_escape(not_before),
        xml_escape(not_after)
    ));
    for (q, tag) in [
        (Qualifier::Deny, "deny_rule"),
        (Qualifier::Allow, "allow_rule"),
    ] {
        let mut publish = Vec::new();
        let mut subscribe = Vec::new();
        for p in &enclave.profiles {
            let r = p.dds_rules(q);
            publish.extend(r.publish);
            subscribe.extend(r.subscribe);
        }
        for v in [&mut publish, &mut subscribe] {
            v.sort();
            v.dedup();
        }
        if !publish.is_empty() || !subscribe.is_empty() {
            out.push_str(&rule(tag, domain_id, &publish, &subscribe));
        }
    }
    let disc = ["ros_discovery_info".to_string()];
    out.push_str(&rule("allow_rule", domain_id, &disc, &disc));
    out.push_str("      <default>DENY</default>\n    </grant>\n  </permissions>\n</dds>\n");
    out
}

/// One `<allow_rule>`/`<deny_rule>` at the grant's indentation.
fn rule(tag: &str, domain_id: &str, publish: &[String], subscribe: &[String]) -> String {
    let mut s = format!(
        "      <{tag}>\n        <domains>\n          <id>{}</id>\n        </domains>\n",
        xml_escape(domain_id)
    );
    for (dir, list) in [("publish", publish), ("subscribe", subscribe)] {
        if list.is_empty() {
            continue;
        }
        s.push_str(&format!("        <{dir}>\n          <topics>\n"));
        for t in list {
            s.push_str(&format!("            <topic>{}</topic>\n", xml_escape(t)));
        }
        s.push_str(&format!("          </topics>\n        </{dir}>\n"));
    }
    s.push_str(&format!("      </{tag}>\n"));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::Policy;

    #[test]
    fn grant_has_rules_discovery_and_default_deny() {
        let p = Policy::allow_all("/a/b");
        let x = permissions_xml(
            &p.enclaves[0],
            "3",
            "2026-01-01T00:00:00+00:00",
            "2036-01-01T00:00:00+00:00",
        );
        let doc = roxmltree::Document::parse(&x).expect("well-formed");
        let grant = doc
            .descendants()
            .find(|n| n.has_tag_name("grant"))
            .expect("grant");
        assert_eq!(grant.attribute("name"), Some("/a/b"));
        let text: Vec<&str> = grant
            .descendants()
            .filter_map(|n| n.text())
            .map(str::trim)
            .collect();
        assert!(text.contains(&"CN=/a/b"));
        assert!(text.contains(&"rt/*") && text.contains(&"ros_discovery_info"));
        assert!(text.contains(&"3") && text.contains(&"DENY"));
        assert!(!x.contains("deny_rule"));
    }
}
