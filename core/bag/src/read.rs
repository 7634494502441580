//! Reading bags: opening a bag directory (validated `metadata.yaml`) or a bare `.mcap`,
//! streaming its messages, the per-topic summary, [`check`] and [`recover`]. Everything goes
//! through the crate's own bounded MCAP reader ([`crate::mcap_read`]).

use crate::mcap_read::{self, ChannelRec, End, MessageView, StreamError, StreamInfo};
use crate::metadata::{BagMetadata, MAX_METADATA_BYTES};
use crate::write::{BagOptions, BagWriter, TopicSpec};
use crate::{io_err, BagError, NotABag, Result};
use rlshap_msgs::cdr::check_dynamic;
use rlshap_msgs::registry::Registry;
use rlshap_msgs::MsgError;
use std::collections::BTreeMap;
use std::io::Read;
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

/// A message as it streams by: borrowed from the reader's buffers.
#[derive(Debug, Clone, Copy)]
pub struct MessageRef<'a> {
    pub topic: &'a str,
    /// `pkg/msg/Type` (empty without a schema).
    pub type_name: &'a str,
    /// The schema text stored with the channel.
    pub schema: &'a [u8],
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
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

fn format_err(path: &Path, e: StreamError) -> BagError {
    match e {
        StreamError::Io(e) => io_err(path, e),
        StreamError::Format(source) => BagError::Read {
            path: path.to_path_buf(),
            source,
        },
    }
}

impl Bag {
    pub fn open(path: &Path) -> Result<Bag> {
        if path.is_dir() {
            let meta_path = path.join("metadata.yaml");
            let text = read_metadata(&meta_path).map_err(|problem| BagError::NotABag {
                path: path.to_path_buf(),
                problem,
            })?;
            let meta = BagMetadata::from_yaml(&text).map_err(|e| BagError::NotABag {
                path: meta_path.clone(),
                problem: e.into(),
            })?;
            let mut files = Vec::new();
            for f in &meta.files {
                let p = path.join(&f.path);
                // Symbolic links must not lead out of the bag directory either.
                if let (Ok(real), Ok(dir)) = (p.canonicalize(), path.canonicalize()) {
                    if !real.starts_with(&dir) {
                        return Err(BagError::NotABag {
                            path: meta_path,
                            problem: NotABag::Outside {
                                file: f.path.clone(),
                                real,
                            },
                        });
                    }
                }
                files.push(p);
            }
            return Ok(Bag {
                path: path.to_path_buf(),
                files,
                metadata: Some(meta),
            });
        }
        if !path.exists() {
            return Err(io_err(
                path,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
            ));
        }
        Ok(Bag {
            path: path.to_path_buf(),
            files: vec![path.to_path_buf()],
            metadata: None,
        })
    }

    /// Calls `f` for every message of every file, in file order, holding at most one record
    /// or chunk in memory.
    pub fn for_each_message(&self, mut f: impl FnMut(MessageRef<'_>) -> Result<()>) -> Result<()> {
        for file in &self.files {
            stream_messages(file, |v| f(message_ref(&v)))?;
        }
        Ok(())
    }

    /// Every message of every file, in file order (log-time order within a file as written).
    pub fn messages(&self) -> Result<Vec<BagMessage>> {
        let mut out = Vec::new();
        self.for_each_message(|m| {
            out.push(BagMessage {
                topic: m.topic.to_string(),
                type_name: m.type_name.to_string(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.to_vec(),
            });
            Ok(())
        })?;
        Ok(out)
    }

    /// The topics with their schemas and message counts (from each file's summary).
    pub fn topics(&self) -> Result<Vec<TopicInfo>> {
        Ok(self.summary()?.topics)
    }

    /// Topics and chunk compressions, from each file's summary section.
    pub fn summary(&self) -> Result<BagSummary> {
        let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
        let mut compressions: Vec<String> = Vec::new();
        for f in &self.files {
            let summary = mcap_read::read_summary(f)
                .map_err(|e| format_err(f, e))?
                .ok_or_else(|| BagError::NoSummary { path: f.clone() })?;
            for c in &summary.chunk_compressions {
                if !compressions.contains(c) {
                    compressions.push(c.clone());
                }
            }
            for (id, ch) in &summary.defs.channels {
                let schema = summary.defs.schemas.get(&ch.schema_id);
                let e = topics.entry(ch.topic.clone()).or_insert_with(|| TopicInfo {
                    spec: spec_of(ch, schema),
                    count: 0,
                });
                e.count = e
                    .count
                    .saturating_add(summary.channel_message_counts.get(id).copied().unwrap_or(0));
            }
        }
        Ok(BagSummary {
            topics: topics.into_values().collect(),
            chunk_compressions: compressions,
        })
    }
}

/// What [`Bag::summary`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct BagSummary {
    pub topics: Vec<TopicInfo>,
    /// MCAP chunk compressions (`""` for uncompressed chunks).
    pub chunk_compressions: Vec<String>,
}

fn read_metadata(path: &Path) -> std::result::Result<String, NotABag> {
    let f = std::fs::File::open(path).map_err(NotABag::NoMetadata)?;
    let mut text = String::new();
    f.take(MAX_METADATA_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(NotABag::Unreadable)?;
    if text.len() as u64 > MAX_METADATA_BYTES {
        return Err(NotABag::TooLarge);
    }
    Ok(text)
}

fn message_ref<'a>(v: &MessageView<'a>) -> MessageRef<'a> {
    MessageRef {
        topic: &v.channel.topic,
        type_name: v.schema.map_or("", |s| s.name.as_str()),
        schema: v.schema.map_or(&[][..], |s| s.data.as_slice()),
        log_time: v.message.log_time,
        publish_time: v.message.publish_time,
        data: v.message.data,
    }
}

fn spec_of(ch: &ChannelRec, schema: Option<&mcap_read::SchemaRec>) -> TopicSpec {
    TopicSpec {
        name: ch.topic.clone(),
        type_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
        schema: schema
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

/// Problems found by [`check`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckReport {
    pub messages: u64,
    pub decoded: u64,
    /// `(topic, problem)`, at most a few per topic.
    pub problems: Vec<(String, String)>,
    pub per_topic: BTreeMap<String, u64>,
}

/// Decodes every message against the schema stored with its channel, streaming (one chunk in
/// memory at a time, each schema parsed once).
pub fn check(bag: &Bag) -> Result<CheckReport> {
    let mut r = CheckReport::default();
    // Parsed schemas by (type name, schema text).
    let mut registries: BTreeMap<(String, Vec<u8>), std::result::Result<Registry, MsgError>> =
        BTreeMap::new();
    bag.for_each_message(|m| {
        r.messages += 1;
        *r.per_topic.entry(m.topic.to_string()).or_insert(0) += 1;
        let key = (m.type_name.to_string(), m.schema.to_vec());
        let reg = registries.entry(key).or_insert_with(|| {
            let schema = String::from_utf8_lossy(m.schema);
            Registry::from_schema(m.type_name, &schema)
        });
        let res = match reg {
            Ok(reg) => check_dynamic(reg, m.type_name, m.data).map_err(|e| e.to_string()),
            Err(e) => Err(format!("schema of {} does not parse: {e}", m.type_name)),
        };
        match res {
            Ok(()) => r.decoded += 1,
            Err(e) => {
                if r.problems.iter().filter(|(t, _)| t == m.topic).count() < 5 {
                    r.problems.push((m.topic.to_string(), e));
                }
            }
        }
        Ok(())
    })?;
    Ok(r)
}

/// What [`recover`] kept.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverReport {
    pub recovered: u64,
    /// Why reading stopped (the truncated or damaged record), if it did.
    pub stopped_at: Option<String>,
    pub metadata: BagMetadata,
}

/// Rebuilds a valid bag in `out_dir` from an MCAP file whose writer was killed (or whose tail
/// is damaged): every message before the first damaged record is kept, chunks whole or not at
/// all; the rest is dropped.
pub fn recover(input: &Path, out_dir: &Path) -> Result<RecoverReport> {
    // A file that is not MCAP at all is an error, not an empty recovery.
    {
        let mut magic = [0u8; 8];
        let mut f = std::fs::File::open(input).map_err(|e| io_err(input, e))?;
        if f.read_exact(&mut magic).is_err() || &magic != mcap_read::MAGIC {
            return Err(BagError::NotABag {
                path: input.to_path_buf(),
                problem: NotABag::BadMagic,
            });
        }
    }
    let mut w = BagWriter::create(BagOptions::new(out_dir))?;
    let mut n = 0u64;
    // Topic name per channel id of the input, once declared in the output.
    let mut declared: BTreeMap<u16, String> = BTreeMap::new();
    let mut info = StreamInfo::default();
    let mut write_err: Option<BagError> = None;
    let res = mcap_read::stream(input, End::DataSection, &mut info, |v| {
        let id = v.channel.id;
        let mut step = || -> Result<()> {
            if let std::collections::btree_map::Entry::Vacant(slot) = declared.entry(id) {
                let mut spec = spec_of(v.channel, v.schema);
                // Two input channels on one topic with different types: keep both, apart.
                if w.has_topic(&spec.name) && !w.same_topic(&spec) {
                    spec.name = format!("{}__channel_{id}", spec.name);
                }
                w.add_topic(spec.clone())?;
                slot.insert(spec.name);
            }
            let topic = declared.get(&id).map(String::as_str).unwrap_or_default();
            w.write(
                topic,
                v.message.log_time,
                v.message.publish_time,
                v.message.data,
            )
        };
        step().map_err(|e| {
            write_err = Some(e);
            mcap_read::McapReadError {
                offset: 0,
                message: "stopped".into(),
            }
        })?;
        n += 1;
        Ok(())
    });
    if let Some(e) = write_err {
        return Err(e);
    }
    let stopped_at = match res {
        Ok(()) => None,
        Err(StreamError::Io(e)) => return Err(io_err(input, e)),
        Err(StreamError::Format(e)) => Some(e.to_string()),
    };
    let metadata = w.finish()?;
    Ok(RecoverReport {
        recovered: n,
        stopped_at,
        metadata,
    })
}

/// Writes every message of `bag` into a new bag with `opts` (compression, chunk size,
/// splitting): payloads, topics, schemas, QoS, hashes and both timestamps stay as they are.
pub fn rewrite(bag: &Bag, opts: BagOptions) -> Result<BagMetadata> {
    let mut w = BagWriter::create(opts)?;
    for file in &bag.files {
        let mut declared: BTreeMap<u16, ()> = BTreeMap::new();
        stream_messages(file, |v| {
            if declared.insert(v.channel.id, ()).is_none() {
                w.add_topic(spec_of(v.channel, v.schema))?;
            }
            w.write(
                &v.channel.topic,
                v.message.log_time,
                v.message.publish_time,
                v.message.data,
            )
        })?;
    }
    w.finish()
}

/// Streams every message of the complete file `file` into `f`; the first error of `f` stops
/// the stream and is returned as it is, a reader error names the file.
fn stream_messages(file: &Path, mut f: impl FnMut(MessageView<'_>) -> Result<()>) -> Result<()> {
    let mut info = StreamInfo::default();
    let mut inner: Option<BagError> = None;
    let res = mcap_read::stream(file, End::Complete, &mut info, |v| {
        f(v).map_err(|e| {
            inner = Some(e);
            mcap_read::McapReadError {
                offset: 0,
                message: "stopped".into(),
            }
        })
    });
    if let Some(e) = inner {
        return Err(e);
    }
    res.map_err(|e| format_err(file, e))
}
