//! The domain governance document `ros2 security create_keystore` writes (sros2's
//! `policy/defaults/dds/governance.xml`): no unauthenticated participants, join access control,
//! encrypted discovery and liveliness, signed RTPS, and for every topic read/write access
//! control with encrypted data and metadata. Only the domain id varies (`ROS_DOMAIN_ID`).

/// The governance XML for `domain_id`, byte for byte as sros2 writes it (lxml's pretty print).
pub fn default_governance(domain_id: &str) -> String {
    format!(
        r#"<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
    <domain_access_rules>
        <domain_rule>
            <domains>
              <id>{domain_id}</id>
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
"#
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn domain_id_is_filled_in() {
        let g = super::default_governance("7");
        assert!(g.contains("<id>7</id>"));
        assert!(roxmltree::Document::parse(&g).is_ok());
    }
}
