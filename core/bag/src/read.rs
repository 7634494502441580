use crate::metadata::BagMetadata;
use crate::write::{mcap_err, BagOptions, BagWriter, TopicSpec};
use crate::{io_err, BagError, Result};
use rlshap_msgs::cdr::decode_dynamic;
use rlshap_msgs::registry::Registry;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    pub topic: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// A topic as recorded (from the MCAP channels).
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub spec: TopicSpec,
    pub count: u64,
}

/// An opened bag: a directory with `metadata.yaml` and MCAP files, or a bare `.mcap`.
#[derive(Debug, Clone)]
pub struct Bag {
    pub path: PathBuf,
    pub files: Vec<PathBuf>,
    pub metadata: Option<BagMetadata>,
}

impl Bag {
    pub fn open(path: &Path) -> Result<Bag> {
        if path.is_dir() {
            let meta_path = path.join("metadata.yaml");
            let text = std::fs::read_to_string(&meta_path).map_err(|e| BagError::NotABag {
                path: path.display().to_string(),
                message: format!("no readable metadata.yaml ({e}); for a bag whose recorder was killed, run `rlshap bag recover` on its .mcap file"),
            })?;
            let meta = BagMetadata::from_yaml(&text).map_err(|m| BagError::NotABag {
                path: meta_path.display().to_string(),
                message: m,
            })?;
            let files = meta.files.iter().map(|f| path.join(&f.path)).collect();
            return Ok(Bag {
                path: path.to_path_buf(),
                files,
                metadata: Some(meta),
            });
        }
        if !path.exists() {
            return Err(io_err(path, "no such file or directory"));
        }
        Ok(Bag {
            path: path.to_path_buf(),
            files: vec![path.to_path_buf()],
            metadata: None,
        })
    }

    /// Every message of every file, in file order (log-time order within a file as written).
    pub fn messages(&self) -> Result<Vec<BagMessage>> {
        let mut out = Vec::new();
        for f in &self.files {
            let buf = read_mcap(f)?;
            for m in mcap::MessageStream::new(&buf).map_err(|e| mcap_err(f, e))? {
                let m = m.map_err(|e| mcap_err(f, e))?;
                out.push(BagMessage {
                    topic: m.channel.topic.clone(),
                    type_name: m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                    data: m.data.into_owned(),
                });
            }
        }
        Ok(out)
    }

    /// The topics with their schemas and message counts.
    pub fn topics(&self) -> Result<Vec<TopicInfo>> {
        let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
        for f in &self.files {
            let buf = read_mcap(f)?;
            let summary = mcap::Summary::read(&buf)
                .map_err(|e| mcap_err(f, e))?
                .ok_or_else(|| BagError::Mcap {
                    path: f.display().to_string(),
                    message: "no summary section (was the writer killed? try `rlshap bag recover`)"
                        .into(),
                })?;
            let counts = summary
                .stats
                .as_ref()
                .map(|s| s.channel_message_counts.clone())
                .unwrap_or_default();
            for (id, ch) in &summary.channels {
                let e = topics.entry(ch.topic.clone()).or_insert_with(|| TopicInfo {
                    spec: spec_of(ch),
                    count: 0,
                });
                e.count += counts.get(id).copied().unwrap_or(0);
            }
        }
        Ok(topics.into_values().collect())
    }
}

fn spec_of(ch: &mcap::Channel) -> TopicSpec {
    TopicSpec {
        name: ch.topic.clone(),
        type_name: ch
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default(),
        schema: ch
            .schema
            .as_ref()
            .map(|s| String::from_utf8_lossy(&s.data).to_string())
            .unwrap_or_default(),
        type_hash: ch
            .metadata
            .get("topic_type_hash")
            .cloned()
            .unwrap_or_default(),
        qos_yaml: ch
            .metadata
            .get("offered_qos_profiles")
            .cloned()
            .unwrap_or_default(),
    }
}

fn read_mcap(path: &Path) -> Result<Vec<u8>> {
    let buf = std::fs::read(path).map_err(|e| io_err(path, e))?;
    if !buf.starts_with(mcap::MAGIC) {
        return Err(BagError::NotABag {
            path: path.display().to_string(),
            message: "not an MCAP file (bad magic)".into(),
        });
    }
    Ok(buf)
}

/// Problems found by [`check`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckReport {
    pub messages: u64,
    pub decoded: u64,
    /// `(topic, problem)`, at most a few per topic.
    pub problems: Vec<(String, String)>,
    pub per_topic: BTreeMap<String, u64>,
}

/// Decodes every message against the schema stored with its channel.
pub fn check(bag: &Bag) -> Result<CheckReport> {
    let mut r = CheckReport::default();
    let mut registries: BTreeMap<String, std::result::Result<Registry, String>> = BTreeMap::new();
    for m in bag.messages()? {
        r.messages += 1;
        *r.per_topic.entry(m.topic.clone()).or_insert(0) += 1;
        let reg = registries.entry(m.topic.clone()).or_insert_with(|| {
            let schema = bag
                .topics()
                .ok()
                .and_then(|ts| ts.into_iter().find(|t| t.spec.name == m.topic))
                .map(|t| t.spec.schema)
                .unwrap_or_default();
            Registry::from_schema(&m.type_name, &schema)
                .map_err(|e| format!("schema of {} does not parse: {e}", m.type_name))
        });
        let res = match reg {
            Ok(reg) => decode_dynamic(reg, &m.type_name, &m.data)
                .map(|_| ())
                .map_err(|e| e.to_string()),
            Err(e) => Err(e.clone()),
        };
        match res {
            Ok(()) => r.decoded += 1,
            Err(e) => {
                if r.problems.iter().filter(|(t, _)| t == &m.topic).count() < 5 {
                    r.problems.push((m.topic.clone(), e));
                }
            }
        }
    }
    Ok(r)
}

/// What [`recover`] kept.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverReport {
    pub recovered: u64,
    /// Why reading stopped (the truncated record), if it did.
    pub stopped_at: Option<String>,
    pub metadata: BagMetadata,
}

/// Rebuilds a valid bag in `out_dir` from an MCAP file whose writer was killed: every message
/// of every complete chunk is kept; the incomplete tail is dropped.
pub fn recover(input: &Path, out_dir: &Path) -> Result<RecoverReport> {
    let buf = read_mcap(input)?;
    let stream =
        mcap::MessageStream::new_with_options(&buf, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|e| mcap_err(input, e))?;
    let mut w = BagWriter::create(BagOptions::new(out_dir))?;
    let (mut n, mut stopped_at) = (0u64, None);
    let mut declared: BTreeMap<u16, ()> = BTreeMap::new();
    for m in stream {
        match m {
            Ok(m) => {
                if declared.insert(m.channel.id, ()).is_none() {
                    w.add_topic(spec_of(&m.channel))?;
                }
                w.write(&m.channel.topic, m.log_time, m.publish_time, &m.data)?;
                n += 1;
            }
            Err(e) => {
                stopped_at = Some(e.to_string());
                break;
            }
        }
    }
    let metadata = w.finish()?;
    Ok(RecoverReport {
        recovered: n,
        stopped_at,
        metadata,
    })
}
