//! The bag writer: MCAP files (profile ros2, chunks, indexes, statistics, split by size) and
//! `metadata.yaml` at `finish()`.

use crate::metadata::{BagMetadata, FileInfo, TopicMetadata};
use crate::{io_err, BagError, Result};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

/// Where an MCAP file's bytes go: a buffered file, or (in unit tests) a writer that fails.
pub(crate) trait Sink: Write + Seek + Send {}
impl<T: Write + Seek + Send> Sink for T {}

type SinkBox = Box<dyn Sink>;

fn file_sink(path: &Path) -> std::io::Result<SinkBox> {
    Ok(Box::new(BufWriter::new(File::create(path)?)))
}

/// MCAP chunk compression, as rosbag2's MCAP storage plugin writes it (its storage presets
/// `zstd_fast`/`zstd_small`, or `compression: Zstd|Lz4` in a storage config): a property of the
/// MCAP chunks, invisible to `metadata.yaml`, whose `compression_format`/`compression_mode`
/// stay empty (those name rosbag2's own per-message/per-file compressor, a different format).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    #[default]
    None,
    Zstd,
    Lz4,
}

impl Compression {
    fn mcap(self) -> Option<mcap::Compression> {
        match self {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        }
    }

    /// The MCAP chunk compression name (`""` for none).
    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "",
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
        }
    }
}

/// Where and how to write a bag.
#[derive(Debug, Clone)]
pub struct BagOptions {
    /// The bag directory; its name is the bag's name. It must not exist, or be empty.
    pub dir: PathBuf,
    pub compression: Compression,
    /// Uncompressed chunk size in bytes (rosbag2's default 768 KiB).
    pub chunk_size: u64,
    /// Start a new file when the current one exceeds this many bytes.
    pub split_bytes: Option<u64>,
    /// Start a new file when the current one spans more than this many nanoseconds.
    pub split_duration_ns: Option<u64>,
}

impl BagOptions {
    pub fn new(dir: impl Into<PathBuf>) -> BagOptions {
        BagOptions {
            dir: dir.into(),
            compression: Compression::None,
            chunk_size: 768 * 1024,
            split_bytes: None,
            split_duration_ns: None,
        }
    }
}

/// A topic of the bag, as a channel describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSpec {
    /// Absolute topic name.
    pub name: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// The `ros2msg` schema text with dependency sections.
    pub schema: String,
    /// `RIHS01_…` or empty.
    pub type_hash: String,
    /// `offered_qos_profiles` YAML.
    pub qos_yaml: String,
}

struct Current {
    writer: mcap::Writer<SinkBox>,
    path: PathBuf,
    channels: BTreeMap<String, u16>,
    info: FileInfo,
    bytes: u64,
    first: Option<u64>,
    last: u64,
}

/// Writes a rosbag2 bag. Call [`BagWriter::finish`]: dropping it leaves a file without summary
/// (which [`crate::recover`] can repair).
pub struct BagWriter {
    opts: BagOptions,
    name: String,
    topics: BTreeMap<String, (TopicSpec, u64)>,
    files: Vec<FileInfo>,
    cur: Option<Current>,
    seq: BTreeMap<String, u32>,
    /// Opens a new MCAP file; a function pointer so unit tests can put a failing writer there.
    open: fn(&Path) -> std::io::Result<SinkBox>,
}

impl BagWriter {
    /// Creates the bag directory (a missing parent is created too).
    pub fn create(opts: BagOptions) -> Result<BagWriter> {
        let dir = &opts.dir;
        if dir.exists() {
            let empty = std::fs::read_dir(dir)
                .map_err(|e| io_err(dir, e))?
                .next()
                .is_none();
            if !dir.is_dir() || !empty {
                return Err(BagError::Invalid(format!(
                    "{}: exists and is not an empty directory (choose a new bag name)",
                    dir.display()
                )));
            }
        }
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .filter(|n| !n.is_empty())
            .ok_or_else(|| {
                BagError::Invalid(format!("{}: a bag directory needs a name", dir.display()))
            })?;
        Ok(BagWriter {
            opts,
            name,
            topics: BTreeMap::new(),
            files: Vec::new(),
            cur: None,
            seq: BTreeMap::new(),
            open: file_sink,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.opts.dir
    }

    /// The MCAP file being written (none before the first message).
    pub fn current_file(&self) -> Option<&Path> {
        self.cur.as_ref().map(|c| c.path.as_path())
    }

    /// Whether a topic of this name was declared.
    pub fn has_topic(&self, name: &str) -> bool {
        self.topics.contains_key(name)
    }

    /// Whether this exact topic (name, type, schema, hash, QoS) was declared.
    pub fn same_topic(&self, spec: &TopicSpec) -> bool {
        self.topics.get(&spec.name).is_some_and(|(s, _)| s == spec)
    }

    /// Declares a topic (idempotent for the same spec).
    pub fn add_topic(&mut self, spec: TopicSpec) -> Result<()> {
        if let Some((old, _)) = self.topics.get(&spec.name) {
            if old != &spec {
                return Err(BagError::Invalid(format!(
                    "topic {} declared twice with different types or QoS",
                    spec.name
                )));
            }
            return Ok(());
        }
        if let Some(cur) = self.cur.as_mut() {
            let id = add_channel(&mut cur.writer, &spec).map_err(|e| mcap_err(&cur.path, e))?;
            cur.channels.insert(spec.name.clone(), id);
        }
        self.topics.insert(spec.name.clone(), (spec, 0));
        Ok(())
    }

    fn open_file(&mut self) -> Result<()> {
        let idx = self.files.len() + usize::from(self.cur.is_some());
        let file_name = format!("{}_{idx}.mcap", self.name);
        let path = self.opts.dir.join(&file_name);
        let f = (self.open)(&path).map_err(|e| io_err(&path, e))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("rlshap {}", env!("CARGO_PKG_VERSION")))
            .compression(self.opts.compression.mcap())
            .chunk_size(Some(self.opts.chunk_size.max(1024)))
            .create(f)
            .map_err(|e| mcap_err(&path, e))?;
        let mut channels = BTreeMap::new();
        for (name, (spec, _)) in &self.topics {
            let id = add_channel(&mut writer, spec).map_err(|e| mcap_err(&path, e))?;
            channels.insert(name.clone(), id);
        }
        self.cur = Some(Current {
            writer,
            path,
            channels,
            info: FileInfo {
                path: file_name,
                starting_time_ns: 0,
                duration_ns: 0,
                message_count: 0,
            },
            bytes: 0,
            first: None,
            last: 0,
        });
        Ok(())
    }

    fn close_file(&mut self) -> Result<()> {
        if let Some(mut cur) = self.cur.take() {
            cur.writer.finish().map_err(|e| mcap_err(&cur.path, e))?;
            cur.info.starting_time_ns = cur.first.unwrap_or(0);
            cur.info.duration_ns = cur.last.saturating_sub(cur.info.starting_time_ns);
            self.files.push(cur.info);
        }
        Ok(())
    }

    /// Writes one message: `data` is the CDR payload as received, `log_time` the receive time
    /// and `publish_time` the source time (ns since the epoch).
    pub fn write(
        &mut self,
        topic: &str,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<()> {
        if !self.topics.contains_key(topic) {
            return Err(BagError::UnknownTopic(topic.to_string()));
        }
        let split = self.cur.as_ref().is_some_and(|c| {
            c.info.message_count > 0
                && (self.opts.split_bytes.is_some_and(|b| c.bytes >= b)
                    || self
                        .opts
                        .split_duration_ns
                        .is_some_and(|d| log_time.saturating_sub(c.first.unwrap_or(log_time)) >= d))
        });
        if split {
            self.close_file()?;
        }
        if self.cur.is_none() {
            self.open_file()?;
        }
        let seq = self.seq.entry(topic.to_string()).or_insert(0);
        *seq = seq.wrapping_add(1);
        let Some(cur) = self.cur.as_mut() else {
            return Err(BagError::Invalid("no open file".into()));
        };
        let channel_id = cur
            .channels
            .get(topic)
            .copied()
            .ok_or_else(|| BagError::UnknownTopic(topic.to_string()))?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *seq,
            log_time,
            publish_time,
        };
        cur.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_err(&cur.path, e))?;
        cur.bytes += data.len() as u64 + 31;
        cur.info.message_count += 1;
        cur.first = Some(cur.first.map_or(log_time, |f| f.min(log_time)));
        cur.last = cur.last.max(log_time);
        if let Some((_, n)) = self.topics.get_mut(topic) {
            *n += 1;
        }
        Ok(())
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.topics.values().map(|(_, n)| n).sum()
    }

    /// Finishes the current file (summary, indexes, statistics) and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagMetadata> {
        if self.cur.is_none() && self.files.is_empty() {
            // An empty bag still gets one valid file with its schemas and channels.
            self.open_file()?;
        }
        let meta_preview = self.metadata_with_current();
        if let Some(cur) = self.cur.as_mut() {
            let md = mcap::records::Metadata {
                name: "rosbag2".into(),
                metadata: BTreeMap::from([(
                    "serialized_metadata".to_string(),
                    meta_preview.to_yaml_body().map_err(BagError::Metadata)?,
                )]),
            };
            cur.writer
                .write_metadata(&md)
                .map_err(|e| mcap_err(&cur.path, e))?;
        }
        self.close_file()?;
        let meta = self.metadata_with_current();
        let path = self.opts.dir.join("metadata.yaml");
        let tmp = self.opts.dir.join(".metadata.yaml.tmp");
        let yaml = meta.to_yaml().map_err(BagError::Metadata)?;
        std::fs::write(&tmp, yaml).map_err(|e| io_err(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))?;
        Ok(meta)
    }

    fn metadata_with_current(&self) -> BagMetadata {
        let mut files = self.files.clone();
        if let Some(c) = &self.cur {
            let mut f = c.info.clone();
            f.starting_time_ns = c.first.unwrap_or(0);
            f.duration_ns = c.last.saturating_sub(f.starting_time_ns);
            files.push(f);
        }
        let start = files
            .iter()
            .filter(|f| f.message_count > 0)
            .map(|f| f.starting_time_ns)
            .min()
            .unwrap_or(0);
        let end = files
            .iter()
            .filter(|f| f.message_count > 0)
            .map(|f| f.starting_time_ns + f.duration_ns)
            .max()
            .unwrap_or(0);
        BagMetadata {
            starting_time_ns: start,
            duration_ns: end.saturating_sub(start),
            message_count: self.message_count(),
            topics: self
                .topics
                .values()
                .map(|(s, n)| TopicMetadata {
                    name: s.name.clone(),
                    type_name: s.type_name.clone(),
                    offered_qos_profiles: s.qos_yaml.clone(),
                    type_description_hash: s.type_hash.clone(),
                    message_count: *n,
                })
                .collect(),
            // Chunk compression is not rosbag2 compression: these stay empty.
            compression: String::new(),
            compression_mode: String::new(),
            files,
            version: crate::metadata::METADATA_VERSION,
            ros_distro: "jazzy".into(),
        }
    }
}

fn add_channel(w: &mut mcap::Writer<SinkBox>, spec: &TopicSpec) -> mcap::McapResult<u16> {
    let schema = w.add_schema(&spec.type_name, "ros2msg", spec.schema.as_bytes())?;
    let meta = BTreeMap::from([
        ("offered_qos_profiles".to_string(), spec.qos_yaml.clone()),
        ("topic_type_hash".to_string(), spec.type_hash.clone()),
    ]);
    w.add_channel(schema, &spec.name, "cdr", &meta)
}

pub(crate) fn mcap_err(path: &Path, source: mcap::McapError) -> BagError {
    BagError::Write {
        path: path.to_path_buf(),
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlshap_msgs::{cdr, schema_text, type_hash, Explanation, Header, RosMsg, Time};
    use std::io::{Error, SeekFrom};

    thread_local! {
        /// Bytes the "disk" of the current test thread holds.
        static LIMIT: std::cell::Cell<u64> = const { std::cell::Cell::new(u64::MAX) };
    }

    /// A file on a disk that fills at `LIMIT` bytes: writes below it succeed (also rewrites,
    /// as when a chunk header is patched), the write that reaches it is short, and every
    /// write beyond fails with `ENOSPC`, as on a full file system.
    struct FullDisk {
        file: File,
        pos: u64,
        limit: u64,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            let room = self.limit.saturating_sub(self.pos);
            if room == 0 && !buf.is_empty() {
                return Err(Error::from_raw_os_error(28));
            }
            let n = buf.len().min(usize::try_from(room).unwrap_or(usize::MAX));
            let n = self.file.write(&buf[..n])?;
            self.pos += n as u64;
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.file.flush()
        }
    }

    impl Seek for FullDisk {
        fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
            self.pos = self.file.seek(to)?;
            Ok(self.pos)
        }
    }

    fn full_disk(path: &Path) -> std::io::Result<SinkBox> {
        Ok(Box::new(BufWriter::new(FullDisk {
            file: File::create(path)?,
            pos: 0,
            limit: LIMIT.with(|l| l.get()),
        })))
    }

    fn explanation(step: u32) -> Vec<u8> {
        let n = 7;
        cdr::encode(&Explanation {
            header: Header {
                stamp: Time::from_nanos(u64::from(step) * 100_000_000),
                frame_id: "longicontrol".into(),
            },
            episode: 0,
            step,
            method: "exact".into(),
            model_id: "ddpg_longicontrol".into(),
            feature_names: (0..n).map(|i| format!("feature_{i}")).collect(),
            feature_values: (0..n).map(|i| f64::from(step) + i as f64).collect(),
            feature_values_normalized: vec![0.5; n],
            shap_values: (0..n).map(|i| i as f64 * 1e-3).collect(),
            base_value: 0.1,
            model_output: 0.2,
            policy_action: 0.2,
            additivity_residual: 0.0,
            background_size: 100,
            compute_time_ms: 1.0,
            ..Default::default()
        })
        .unwrap()
    }

    fn writer(dir: &Path, compression: Compression, chunk_size: u64) -> BagWriter {
        let mut w = BagWriter::create(BagOptions {
            compression,
            chunk_size,
            ..BagOptions::new(dir)
        })
        .unwrap();
        w.open = full_disk;
        w.add_topic(TopicSpec {
            name: "/longicontrol/explanation".into(),
            type_name: Explanation::TYPE_NAME.into(),
            schema: schema_text(Explanation::TYPE_NAME).unwrap(),
            type_hash: type_hash(Explanation::TYPE_NAME).unwrap(),
            qos_yaml: crate::offered_qos_yaml(10, true, false),
        })
        .unwrap();
        w
    }

    #[test]
    fn a_full_disk_mid_run_is_a_clear_error_and_the_complete_chunks_are_recoverable() {
        const DISK: u64 = 256 * 1024;
        LIMIT.with(|l| l.set(DISK));
        for compression in [Compression::None, Compression::Zstd] {
            let d = tempfile::tempdir().unwrap();
            let dir = d.path().join("full");
            let mut w = writer(&dir, compression, 4096);
            let mut sent = Vec::new();
            let err = loop {
                let step = sent.len() as u32;
                assert!(step < 1_000_000, "the writer never failed");
                let data = explanation(step);
                let t = 1_000_000_000 + u64::from(step) * 100_000_000;
                match w.write("/longicontrol/explanation", t, t, &data) {
                    Ok(()) => sent.push(data),
                    Err(e) => break e.to_string(),
                }
            };
            let file = dir.join("full_0.mcap");
            assert!(
                err.contains(&file.display().to_string())
                    && err.contains("No space left on device"),
                "{compression:?}: {err}"
            );
            // Further writes and finishing fail cleanly too.
            assert!(w
                .write("/longicontrol/explanation", 1, 1, &sent[0])
                .is_err());
            let fin = w.finish().unwrap_err().to_string();
            assert!(fin.contains("full_0.mcap"), "{fin}");
            assert!(!dir.join("metadata.yaml").exists());

            // The disk is full; every complete chunk is recoverable.
            assert_eq!(std::fs::metadata(&file).unwrap().len(), DISK);
            let out = d.path().join("recovered");
            let r = crate::recover(&file, &out).unwrap();
            assert!(r.stopped_at.is_some());
            let back = crate::Bag::open(&out).unwrap().messages().unwrap();
            assert_eq!(back.len() as u64, r.recovered);
            assert!(
                !back.is_empty() && back.len() < sent.len(),
                "{compression:?}: {} of {}",
                back.len(),
                sent.len()
            );
            for (k, m) in back.iter().enumerate() {
                assert_eq!(m.data, sent[k], "{compression:?}: message {k}");
            }
            // Lost are only the messages that had not reached the file: the buffered writer's
            // 8 KiB (compressed) and the chunk crossing the limit.
            let len = sent[0].len() as f64;
            let ratio = (sent.len() as f64 * len / DISK as f64).max(1.0);
            let bound = ((8192.0 * ratio + 2.0 * 4096.0) / len).ceil() as usize + 2;
            assert!(
                sent.len() - back.len() <= bound,
                "{compression:?}: recovered {} of {} (bound {bound})",
                back.len(),
                sent.len()
            );
            eprintln!(
                "{compression:?}: {} written, {} recovered, error: {err}",
                sent.len(),
                back.len()
            );
        }
    }

    #[test]
    fn a_full_disk_while_finishing_is_a_clear_error() {
        let write = |dir: &Path| {
            let mut w = writer(dir, Compression::None, 768 * 1024);
            for step in 0..20 {
                let t = 1_000_000_000 + u64::from(step) * 100_000_000;
                w.write("/longicontrol/explanation", t, t, &explanation(step))
                    .unwrap();
            }
            w.finish()
        };
        let d = tempfile::tempdir().unwrap();
        LIMIT.with(|l| l.set(u64::MAX));
        write(&d.path().join("roomy")).unwrap();
        let size = std::fs::metadata(d.path().join("roomy/roomy_0.mcap"))
            .unwrap()
            .len();
        // The messages fit, the summary does not.
        LIMIT.with(|l| l.set(size - 100));
        let e = write(&d.path().join("late")).unwrap_err().to_string();
        assert!(
            e.contains("late_0.mcap") && e.contains("No space left on device"),
            "{e}"
        );
        assert!(!d.path().join("late/metadata.yaml").exists());
        // The data section is complete: recover keeps all 20 messages.
        let r = crate::recover(&d.path().join("late/late_0.mcap"), &d.path().join("r")).unwrap();
        assert_eq!(r.recovered, 20);
    }
}
