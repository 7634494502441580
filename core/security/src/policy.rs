//! SROS2 policy files: which topics, services and actions each enclave may use.
//!
//! The format is sros2's `policy.xsd` (version 0.2.0):
//! `<policy><enclaves><enclave path="/x"><profiles><profile ns="/" node="n">` with
//! `<topics publish="ALLOW" subscribe="DENY"><topic>name</topic></topics>`, `<services
//! request=… reply=…>` and `<actions call=… execute=…>`. Names resolve as in ROS 2: absolute
//! (`/a`), private (`~a` → `<ns>/<node>/a`) or relative (`a` → `<ns>/a`). [`Profile::dds_rules`]
//! maps them onto DDS topic names exactly as sros2's `permissions.xsl` does (`rt/`, `rq/…Request`,
//! `rr/…Reply`, the five topics of an action).

use crate::SecurityError;
use std::path::Path;

/// ALLOW or DENY.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Qualifier {
    Allow,
    Deny,
}

/// What a rule grants, per kind of name (the policy's attributes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verb {
    Publish,
    Subscribe,
    Request,
    Reply,
    Call,
    Execute,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Topics,
    Services,
    Actions,
}

/// One `<topics>`/`<services>`/`<actions>` element.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    pub kind: Kind,
    pub verbs: Vec<(Verb, Qualifier)>,
    pub names: Vec<String>,
}

/// One `<profile ns node>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    pub ns: String,
    pub node: String,
    pub rules: Vec<Rule>,
}

/// One `<enclave path>`: its profiles.
#[derive(Debug, Clone, PartialEq)]
pub struct EnclavePolicy {
    pub path: String,
    pub profiles: Vec<Profile>,
}

/// A whole policy file.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    pub enclaves: Vec<EnclavePolicy>,
}

/// DDS topic names a grant allows or denies, per direction.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DdsRules {
    pub publish: Vec<String>,
    pub subscribe: Vec<String>,
}

impl Policy {
    /// sros2's default for `create_enclave`: everything allowed (`/*` for all three kinds).
    pub fn allow_all(enclave: &str) -> Policy {
        let all = |kind, verbs: [Verb; 2]| Rule {
            kind,
            verbs: verbs.iter().map(|v| (*v, Qualifier::Allow)).collect(),
            names: vec!["/*".to_string()],
        };
        Policy {
            enclaves: vec![EnclavePolicy {
                path: enclave.to_string(),
                profiles: vec![Profile {
                    ns: "/".into(),
                    node: "default".into(),
                    rules: vec![
                        all(Kind::Topics, [Verb::Publish, Verb::Subscribe]),
                        all(Kind::Services, [Verb::Reply, Verb::Request]),
                        all(Kind::Actions, [Verb::Call, Verb::Execute]),
                    ],
                }],
            }],
        }
    }

    /// Reads a policy file; errors name the file and, for XML errors, the position.
    pub fn load(path: &Path) -> Result<Policy, SecurityError> {
        let text = std::fs::read_to_string(path).map_err(|source| SecurityError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses policy XML (`origin` names it in errors).
    pub fn parse(text: &str, origin: &Path) -> Result<Policy, SecurityError> {
        let doc = roxmltree::Document::parse(text).map_err(|source| SecurityError::Xml {
            path: origin.to_path_buf(),
            source,
        })?;
        let bad = |node: roxmltree::Node, problem: String| {
            let pos = doc.text_pos_at(node.range().start);
            SecurityError::File {
                path: origin.to_path_buf(),
                problem: format!("line {} column {}: {problem}", pos.row, pos.col),
            }
        };
        let root = doc.root_element();
        if root.tag_name().name() != "policy" {
            return Err(bad(root, "the root element must be <policy>".into()));
        }
        let mut enclaves = Vec::new();
        for e in elements(root) {
            if e.tag_name().name() != "enclaves" {
                return Err(bad(
                    e,
                    format!("unexpected <{}> in <policy>", e.tag_name().name()),
                ));
            }
            for enc in elements(e) {
                if enc.tag_name().name() != "enclave" {
                    return Err(bad(
                        enc,
                        format!("expected <enclave>, found <{}>", enc.tag_name().name()),
                    ));
                }
                let path = enc
                    .attribute("path")
                    .ok_or_else(|| bad(enc, "<enclave> has no path".into()))?;
                crate::validate_enclave_name(path).map_err(|err| bad(enc, err.to_string()))?;
                let mut profiles = Vec::new();
                for ps in elements(enc) {
                    if ps.tag_name().name() != "profiles" {
                        return Err(bad(
                            ps,
                            format!("expected <profiles>, found <{}>", ps.tag_name().name()),
                        ));
                    }
                    for p in elements(ps) {
                        profiles.push(parse_profile(p, &bad)?);
                    }
                }
                enclaves.push(EnclavePolicy {
                    path: path.to_string(),
                    profiles,
                });
            }
        }
        Ok(Policy { enclaves })
    }

    /// The enclave with this path.
    pub fn enclave(&self, path: &str) -> Option<&EnclavePolicy> {
        self.enclaves.iter().find(|e| e.path == path)
    }
}

fn elements<'a, 'i>(n: roxmltree::Node<'a, 'i>) -> impl Iterator<Item = roxmltree::Node<'a, 'i>> {
    n.children().filter(|c| c.is_element())
}

fn parse_profile<'a, 'i>(
    p: roxmltree::Node<'a, 'i>,
    bad: &impl Fn(roxmltree::Node<'a, 'i>, String) -> SecurityError,
) -> Result<Profile, SecurityError> {
    if p.tag_name().name() != "profile" {
        return Err(bad(
            p,
            format!("expected <profile>, found <{}>", p.tag_name().name()),
        ));
    }
    let ns = p
        .attribute("ns")
        .ok_or_else(|| bad(p, "<profile> has no ns".into()))?;
    let node = p
        .attribute("node")
        .ok_or_else(|| bad(p, "<profile> has no node".into()))?;
    let mut rules = Vec::new();
    for r in elements(p) {
        let (kind, item, allowed): (Kind, &str, &[(&str, Verb)]) = match r.tag_name().name() {
            "topics" => (
                Kind::Topics,
                "topic",
                &[("publish", Verb::Publish), ("subscribe", Verb::Subscribe)],
            ),
            "services" => (
                Kind::Services,
                "service",
                &[("request", Verb::Request), ("reply", Verb::Reply)],
            ),
            "actions" => (
                Kind::Actions,
                "action",
                &[("call", Verb::Call), ("execute", Verb::Execute)],
            ),
            other => return Err(bad(r, format!("unexpected <{other}> in <profile>"))),
        };
        let mut verbs = Vec::new();
        for a in r.attributes() {
            let verb = allowed
                .iter()
                .find(|(n, _)| *n == a.name())
                .map(|(_, v)| *v)
                .ok_or_else(|| {
                    bad(
                        r,
                        format!("<{}> has no attribute '{}'", r.tag_name().name(), a.name()),
                    )
                })?;
            let q = match a.value() {
                "ALLOW" => Qualifier::Allow,
                "DENY" => Qualifier::Deny,
                v => {
                    return Err(bad(
                        r,
                        format!("{}='{v}': expected ALLOW or DENY", a.name()),
                    ))
                }
            };
            verbs.push((verb, q));
        }
        let mut names = Vec::new();
        for n in elements(r) {
            if n.tag_name().name() != item {
                return Err(bad(
                    n,
                    format!("expected <{item}>, found <{}>", n.tag_name().name()),
                ));
            }
            let name = n.text().unwrap_or("").trim();
            if name.is_empty() {
                return Err(bad(n, format!("empty <{item}>")));
            }
            names.push(name.to_string());
        }
        rules.push(Rule { kind, verbs, names });
    }
    Ok(Profile {
        ns: ns.to_string(),
        node: node.to_string(),
        rules,
    })
}

impl Profile {
    /// A name as ROS 2 resolves it in this profile's namespace and node.
    pub fn fully_qualified(&self, name: &str) -> String {
        let ns = if self.ns.ends_with('/') {
            self.ns.clone()
        } else {
            format!("{}/", self.ns)
        };
        if name.starts_with('/') {
            name.to_string()
        } else if let Some(private) = name.strip_prefix('~') {
            format!("{ns}{}{private}", self.node)
        } else {
            format!("{ns}{name}")
        }
    }

    /// The DDS topic names this profile grants with `qualifier`, as sros2's permissions.xsl.
    pub fn dds_rules(&self, qualifier: Qualifier) -> DdsRules {
        let mut out = DdsRules::default();
        for rule in &self.rules {
            for (verb, q) in &rule.verbs {
                if *q != qualifier {
                    continue;
                }
                for name in &rule.names {
                    let f = self.fully_qualified(name);
                    let (p, s) = (&mut out.publish, &mut out.subscribe);
                    let act = |s: &str| format!("{f}/_action/{s}");
                    match (rule.kind, verb) {
                        (Kind::Topics, Verb::Publish) => p.push(format!("rt{f}")),
                        (Kind::Topics, Verb::Subscribe) => s.push(format!("rt{f}")),
                        (Kind::Services, Verb::Request) => {
                            p.push(format!("rq{f}Request"));
                            s.push(format!("rr{f}Reply"));
                        }
                        (Kind::Services, Verb::Reply) => {
                            p.push(format!("rr{f}Reply"));
                            s.push(format!("rq{f}Request"));
                        }
                        (Kind::Actions, Verb::Call) => {
                            for g in ["cancel_goal", "get_result", "send_goal"] {
                                p.push(format!("rq{}Request", act(g)));
                                s.push(format!("rr{}Reply", act(g)));
                            }
                            s.push(format!("rt{}", act("feedback")));
                            s.push(format!("rt{}", act("status")));
                        }
                        (Kind::Actions, Verb::Execute) => {
                            for g in ["cancel_goal", "get_result", "send_goal"] {
                                p.push(format!("rr{}Reply", act(g)));
                                s.push(format!("rq{}Request", act(g)));
                            }
                            p.push(format!("rt{}", act("feedback")));
                            p.push(format!("rt{}", act("status")));
                        }
                        // The parser only pairs verbs with their own kind.
                        _ => {}
                    }
                }
            }
        }
        for v in [&mut out.publish, &mut out.subscribe] {
            v.sort();
            v.dedup();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<policy version="0.2.0">
  <enclaves>
    <enclave path="/talker">
      <profiles>
        <profile ns="/ns" node="talker">
          <topics publish="ALLOW"><topic>chatter</topic><topic>/abs</topic></topics>
          <topics subscribe="DENY"><topic>~/private</topic></topics>
          <services reply="ALLOW"><service>~/get_parameters</service></services>
          <actions call="ALLOW"><action>/fib</action></actions>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>"#;

    #[test]
    fn names_map_to_dds_topics_as_sros2() {
        let p = Policy::parse(SAMPLE, Path::new("t.xml")).expect("parses");
        let prof = &p.enclave("/talker").expect("enclave").profiles[0];
        let allow = prof.dds_rules(Qualifier::Allow);
        assert_eq!(
            allow.publish,
            vec![
                "rq/fib/_action/cancel_goalRequest",
                "rq/fib/_action/get_resultRequest",
                "rq/fib/_action/send_goalRequest",
                "rr/ns/talker/get_parametersReply",
                "rt/abs",
                "rt/ns/chatter",
            ]
        );
        assert!(allow
            .subscribe
            .contains(&"rq/ns/talker/get_parametersRequest".to_string()));
        assert!(allow
            .subscribe
            .contains(&"rt/fib/_action/status".to_string()));
        let deny = prof.dds_rules(Qualifier::Deny);
        assert_eq!(deny.subscribe, vec!["rt/ns/talker/private"]);
        assert!(deny.publish.is_empty());
    }

    #[test]
    fn errors_name_the_place() {
        let e = Policy::parse(
            &SAMPLE.replace("publish=\"ALLOW\"", "publish=\"YES\""),
            Path::new("p.xml"),
        )
        .expect_err("bad qualifier");
        let m = e.to_string();
        assert!(
            m.starts_with("p.xml: line 7 column") && m.contains("ALLOW or DENY"),
            "{m}"
        );
        assert!(Policy::parse("<policy><enclaves>", Path::new("p.xml")).is_err());
        let m = Policy::parse(&SAMPLE.replace("/talker\"", "talker\""), Path::new("p.xml"))
            .expect_err("bad enclave")
            .to_string();
        assert!(m.contains("must start with '/'"), "{m}");
    }
}
