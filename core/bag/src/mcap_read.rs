//! A streaming MCAP reader that trusts nothing in the file.
//!
//! Every length read from the file is checked against the bytes that remain (in the file, the
//! record or the chunk) before it is used, and no allocation is sized by the file beyond a
//! stated limit ([`MAX_RECORD`], [`MAX_CHUNK`]): a record is read whole only once its length
//! has been checked, a chunk is decompressed into a buffer bounded by its declared (and
//! limited) uncompressed size, and the decompressed size and CRC must match. Memory use is
//! therefore bounded by the largest record or chunk, not by the size of the file.
//!
//! The `mcap` crate is used for writing only; this module is the only MCAP reader.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// The MCAP magic at the start and end of a file.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The largest record (outside chunks) or compressed chunk this reader accepts.
pub const MAX_RECORD: u64 = 512 << 20;
/// The largest uncompressed chunk this reader accepts.
pub const MAX_CHUNK: u64 = 512 << 20;

const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_CHUNK_INDEX: u8 = 0x08;
const OP_ATTACHMENT: u8 = 0x09;
const OP_STATISTICS: u8 = 0x0B;
const OP_METADATA: u8 = 0x0C;
const OP_DATA_END: u8 = 0x0F;

/// Why a file could not be read; `offset` is the byte offset of the offending record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message} (at byte {offset})")]
pub struct McapReadError {
    pub offset: u64,
    pub message: String,
}

type R<T> = std::result::Result<T, McapReadError>;

fn fail<T>(offset: u64, message: impl Into<String>) -> R<T> {
    Err(McapReadError {
        offset,
        message: message.into(),
    })
}

/// A Schema record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaRec {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A Channel record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelRec {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// A Message record (its payload borrowed from the record or chunk buffer).
#[derive(Debug, Clone, Copy)]
pub struct MessageRec<'a> {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

/// A message with the channel and schema it was recorded on.
#[derive(Debug, Clone, Copy)]
pub struct MessageView<'a> {
    pub channel: &'a ChannelRec,
    pub schema: Option<&'a SchemaRec>,
    pub message: MessageRec<'a>,
}

/// A bounded cursor over a record body.
struct Cur<'a> {
    buf: &'a [u8],
    pos: usize,
    /// File offset of the record, for messages.
    at: u64,
    what: &'static str,
}

impl<'a> Cur<'a> {
    fn new(buf: &'a [u8], at: u64, what: &'static str) -> Cur<'a> {
        Cur {
            buf,
            pos: 0,
            at,
            what,
        }
    }

    fn left(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn bytes(&mut self, n: u64, field: &str) -> R<&'a [u8]> {
        if n > self.left() as u64 {
            return fail(
                self.at,
                format!(
                    "{} record: {field} needs {n} bytes, only {} remain",
                    self.what,
                    self.left()
                ),
            );
        }
        let n = n as usize;
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &str) -> R<[u8; N]> {
        let b = self.bytes(N as u64, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        Ok(out)
    }

    fn u16(&mut self, field: &str) -> R<u16> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    fn u32(&mut self, field: &str) -> R<u32> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    fn u64(&mut self, field: &str) -> R<u64> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }

    fn string(&mut self, field: &str) -> R<String> {
        let n = self.u32(field)?;
        let b = self.bytes(u64::from(n), field)?;
        String::from_utf8(b.to_vec()).or_else(|_| {
            fail(
                self.at,
                format!("{} record: {field} is not UTF-8", self.what),
            )
        })
    }

    fn bytes_u32(&mut self, field: &str) -> R<&'a [u8]> {
        let n = self.u32(field)?;
        self.bytes(u64::from(n), field)
    }

    fn bytes_u64(&mut self, field: &str) -> R<&'a [u8]> {
        let n = self.u64(field)?;
        self.bytes(n, field)
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = &self.buf[self.pos..];
        self.pos = self.buf.len();
        s
    }

    /// A `Map<string, string>`: a u32 byte length, then key/value strings.
    fn string_map(&mut self, field: &str) -> R<BTreeMap<String, String>> {
        let body = self.bytes_u32(field)?;
        let mut c = Cur::new(body, self.at, self.what);
        let mut out = BTreeMap::new();
        while c.left() > 0 {
            let k = c.string(field)?;
            let v = c.string(field)?;
            out.insert(k, v);
        }
        Ok(out)
    }
}

fn parse_schema(body: &[u8], at: u64) -> R<SchemaRec> {
    let mut c = Cur::new(body, at, "Schema");
    let id = c.u16("id")?;
    let name = c.string("name")?;
    let encoding = c.string("encoding")?;
    let data = c.bytes_u32("data")?.to_vec();
    if id == 0 {
        return fail(at, "Schema record with the reserved id 0");
    }
    Ok(SchemaRec {
        id,
        name,
        encoding,
        data,
    })
}

fn parse_channel(body: &[u8], at: u64) -> R<ChannelRec> {
    let mut c = Cur::new(body, at, "Channel");
    Ok(ChannelRec {
        id: c.u16("id")?,
        schema_id: c.u16("schema_id")?,
        topic: c.string("topic")?,
        message_encoding: c.string("message_encoding")?,
        metadata: c.string_map("metadata")?,
    })
}

fn parse_message(body: &[u8], at: u64) -> R<MessageRec<'_>> {
    let mut c = Cur::new(body, at, "Message");
    Ok(MessageRec {
        channel_id: c.u16("channel_id")?,
        sequence: c.u32("sequence")?,
        log_time: c.u64("log_time")?,
        publish_time: c.u64("publish_time")?,
        data: c.rest(),
    })
}

/// The schemas and channels seen so far; a redefinition must be identical.
#[derive(Debug, Default, Clone)]
pub struct Defs {
    pub schemas: BTreeMap<u16, SchemaRec>,
    pub channels: BTreeMap<u16, ChannelRec>,
}

impl Defs {
    fn add_schema(&mut self, s: SchemaRec, at: u64) -> R<()> {
        match self.schemas.get(&s.id) {
            Some(old) if old != &s => fail(
                at,
                format!("Schema {} redefined with different content", s.id),
            ),
            Some(_) => Ok(()),
            None => {
                self.schemas.insert(s.id, s);
                Ok(())
            }
        }
    }

    fn add_channel(&mut self, c: ChannelRec, at: u64) -> R<()> {
        if c.schema_id != 0 && !self.schemas.contains_key(&c.schema_id) {
            return fail(
                at,
                format!(
                    "Channel {} ({}) refers to schema {}, which is not defined before it",
                    c.id, c.topic, c.schema_id
                ),
            );
        }
        match self.channels.get(&c.id) {
            Some(old) if old != &c => fail(
                at,
                format!("Channel {} redefined with different content", c.id),
            ),
            Some(_) => Ok(()),
            None => {
                self.channels.insert(c.id, c);
                Ok(())
            }
        }
    }

    fn view<'a>(&'a self, m: MessageRec<'a>, at: u64) -> R<MessageView<'a>> {
        let Some(channel) = self.channels.get(&m.channel_id) else {
            return fail(
                at,
                format!(
                    "Message on channel {}, which is not defined before it",
                    m.channel_id
                ),
            );
        };
        Ok(MessageView {
            channel,
            schema: self.schemas.get(&channel.schema_id),
            message: m,
        })
    }
}

/// Decompresses a chunk's records into a buffer of exactly `size` bytes.
fn decompress(compression: &str, data: &[u8], size: u64, at: u64) -> R<Vec<u8>> {
    let mut out = Vec::new();
    let mut limited = |r: &mut dyn Read| -> R<()> {
        // At most `size + 1` bytes are taken: one more than declared is an error.
        let mut take = r.take(size + 1);
        // Grow with the data actually produced (a lying size field costs nothing).
        let mut block = [0u8; 64 * 1024];
        loop {
            match take.read(&mut block) {
                Ok(0) => return Ok(()),
                Ok(n) => out.extend_from_slice(&block[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return fail(at, format!("Chunk: {compression} data is corrupt: {e}")),
            }
        }
    };
    match compression {
        "zstd" => {
            let mut d = zstd::stream::read::Decoder::with_buffer(data)
                .map_err(|e| McapReadError {
                    offset: at,
                    message: format!("Chunk: zstd decoder: {e}"),
                })?
                .single_frame();
            limited(&mut d)?;
        }
        "lz4" => {
            let mut d = lz4::Decoder::new(data).map_err(|e| McapReadError {
                offset: at,
                message: format!("Chunk: lz4 data is corrupt: {e}"),
            })?;
            limited(&mut d)?;
        }
        other => {
            return fail(
                at,
                format!("Chunk: unsupported compression '{other}' (none, zstd and lz4 are)"),
            )
        }
    }
    if out.len() as u64 != size {
        return fail(
            at,
            format!(
                "Chunk: {compression} data decompresses to {}{} bytes, the chunk declares {size}",
                if out.len() as u64 > size {
                    "more than "
                } else {
                    ""
                },
                out.len().min(usize::try_from(size).unwrap_or(usize::MAX)),
            ),
        );
    }
    Ok(out)
}

/// Reads the records of a chunk, calling `f` for each message.
fn read_chunk(
    body: &[u8],
    at: u64,
    defs: &mut Defs,
    f: &mut dyn FnMut(MessageView<'_>) -> R<()>,
) -> R<()> {
    let mut c = Cur::new(body, at, "Chunk");
    let _start = c.u64("message_start_time")?;
    let _end = c.u64("message_end_time")?;
    let size = c.u64("uncompressed_size")?;
    let crc = c.u32("uncompressed_crc")?;
    let compression = c.string("compression")?;
    let records = c.bytes_u64("records")?;
    if size > MAX_CHUNK {
        return fail(
            at,
            format!("Chunk: uncompressed size {size} exceeds this reader's limit of {MAX_CHUNK}"),
        );
    }
    let owned;
    let data: &[u8] = if compression.is_empty() {
        if records.len() as u64 != size {
            return fail(
                at,
                format!(
                    "Chunk: {} bytes of uncompressed records, the chunk declares {size}",
                    records.len()
                ),
            );
        }
        records
    } else {
        owned = decompress(&compression, records, size, at)?;
        &owned
    };
    if crc != 0 {
        let actual = crc32fast::hash(data);
        if actual != crc {
            return fail(
                at,
                format!("Chunk: CRC mismatch (stored {crc:08x}, computed {actual:08x})"),
            );
        }
    }
    let mut c = Cur::new(data, at, "Chunk");
    // First pass: parse every record (a chunk is all or nothing); second: deliver.
    let mut items: Vec<(u8, &[u8])> = Vec::new();
    while c.left() > 0 {
        let op = c.array::<1>("opcode")?[0];
        let body = c.bytes_u64("record")?;
        items.push((op, body));
    }
    let mut msgs = Vec::new();
    for (op, body) in items {
        match op {
            OP_SCHEMA => defs.add_schema(parse_schema(body, at)?, at)?,
            OP_CHANNEL => defs.add_channel(parse_channel(body, at)?, at)?,
            OP_MESSAGE => {
                let m = parse_message(body, at)?;
                defs.view(m, at)?;
                msgs.push(m);
            }
            op if op >= 0x80 => {}
            op => {
                return fail(
                    at,
                    format!("Chunk: record opcode 0x{op:02x} is not allowed inside a chunk"),
                )
            }
        }
    }
    for m in msgs {
        f(defs.view(m, at)?)?;
    }
    Ok(())
}

/// What [`stream`] does when the file ends early.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// The file must end with a footer and the closing magic.
    Complete,
    /// Stop quietly at the data section's end (the summary is not read).
    DataSection,
}

/// How far [`stream`] got.
#[derive(Debug, Clone, Default)]
pub struct StreamInfo {
    pub profile: String,
    pub library: String,
    pub defs: Defs,
    /// `(name, metadata)` of the Metadata records.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    pub messages: u64,
    /// Chunk compressions seen (`""` for uncompressed chunks).
    pub chunk_compressions: Vec<String>,
}

/// Reads an MCAP file record by record, calling `f` for every message (in file order). On an
/// error the messages delivered so far stay delivered; the error names the offending record.
pub fn stream(
    path: &Path,
    end: End,
    info: &mut StreamInfo,
    mut f: impl FnMut(MessageView<'_>) -> R<()>,
) -> std::result::Result<(), StreamError> {
    let file = File::open(path).map_err(StreamError::Io)?;
    let len = file.metadata().map_err(StreamError::Io)?.len();
    let mut r = BufReader::with_capacity(256 * 1024, file);
    stream_from(&mut r, len, end, info, &mut f).map_err(StreamError::Format)
}

/// An I/O error opening the file, or a format error in it.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    #[error("{0}")]
    Io(std::io::Error),
    #[error("{0}")]
    Format(McapReadError),
}

fn read_exact(r: &mut dyn Read, buf: &mut [u8], at: u64, what: &str) -> R<()> {
    r.read_exact(buf).or_else(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            fail(at, format!("file ends inside {what} (truncated)"))
        } else {
            fail(at, format!("reading {what}: {e}"))
        }
    })
}

/// Reads a record body of `len` bytes, checked against the bytes left in the file.
fn read_body(r: &mut dyn Read, len: u64, left: u64, at: u64, what: &str) -> R<Vec<u8>> {
    if len > left {
        return fail(
            at,
            format!("{what} record length {len} exceeds the {left} bytes left in the file (truncated or corrupt)"),
        );
    }
    if len > MAX_RECORD {
        return fail(
            at,
            format!("{what} record length {len} exceeds this reader's limit of {MAX_RECORD}"),
        );
    }
    let mut body = vec![0u8; len as usize];
    read_exact(r, &mut body, at, what)?;
    Ok(body)
}

fn op_name(op: u8) -> &'static str {
    match op {
        OP_HEADER => "Header",
        OP_FOOTER => "Footer",
        OP_SCHEMA => "Schema",
        OP_CHANNEL => "Channel",
        OP_MESSAGE => "Message",
        OP_CHUNK => "Chunk",
        OP_MESSAGE_INDEX => "MessageIndex",
        OP_CHUNK_INDEX => "ChunkIndex",
        OP_ATTACHMENT => "Attachment",
        OP_STATISTICS => "Statistics",
        OP_METADATA => "Metadata",
        OP_DATA_END => "DataEnd",
        0x0A => "AttachmentIndex",
        0x0D => "MetadataIndex",
        0x0E => "SummaryOffset",
        _ => "unknown",
    }
}

fn stream_from(
    r: &mut dyn Read,
    len: u64,
    end: End,
    info: &mut StreamInfo,
    f: &mut dyn FnMut(MessageView<'_>) -> R<()>,
) -> R<()> {
    let mut magic = [0u8; 8];
    if len < 8 {
        return fail(0, "not an MCAP file (shorter than the magic)");
    }
    read_exact(r, &mut magic, 0, "the magic")?;
    if &magic != MAGIC {
        return fail(0, "not an MCAP file (bad magic)");
    }
    let mut pos = 8u64;
    let mut first = true;
    loop {
        let at = pos;
        if pos == len {
            return match end {
                End::Complete => fail(at, "file ends without a footer (truncated)"),
                End::DataSection => fail(at, "file ends without a data end record (truncated)"),
            };
        }
        let mut head = [0u8; 9];
        if len - pos < 9 {
            return fail(at, "file ends inside a record header (truncated)");
        }
        read_exact(r, &mut head, at, "a record header")?;
        pos += 9;
        let op = head[0];
        let mut l = [0u8; 8];
        l.copy_from_slice(&head[1..]);
        let rec_len = u64::from_le_bytes(l);
        let name = op_name(op);
        if first && op != OP_HEADER {
            return fail(at, "the first record is not a Header");
        }
        let body = read_body(r, rec_len, len - pos, at, name)?;
        pos += rec_len;
        match op {
            OP_HEADER => {
                if !first {
                    return fail(at, "a second Header record");
                }
                let mut c = Cur::new(&body, at, "Header");
                info.profile = c.string("profile")?;
                info.library = c.string("library")?;
            }
            OP_FOOTER => {
                if end == End::DataSection {
                    return Ok(());
                }
                let mut c = Cur::new(&body, at, "Footer");
                c.u64("summary_start")?;
                c.u64("summary_offset_start")?;
                c.u32("summary_crc")?;
                if len - pos != 8 {
                    return fail(
                        at,
                        "Footer not followed by the closing magic at the end of the file",
                    );
                }
                read_exact(r, &mut magic, pos, "the closing magic")?;
                if &magic != MAGIC {
                    return fail(pos, "bad closing magic (truncated or corrupt)");
                }
                return Ok(());
            }
            OP_SCHEMA => info.defs.add_schema(parse_schema(&body, at)?, at)?,
            OP_CHANNEL => info.defs.add_channel(parse_channel(&body, at)?, at)?,
            OP_MESSAGE => {
                let m = parse_message(&body, at)?;
                let v = info.defs.view(m, at)?;
                info.messages += 1;
                f(v)?;
            }
            OP_CHUNK => {
                let mut c = Cur::new(&body, at, "Chunk");
                c.bytes(28, "header")?;
                let compression = c.string("compression")?;
                if !info.chunk_compressions.contains(&compression) {
                    info.chunk_compressions.push(compression);
                }
                let mut n = 0u64;
                read_chunk(&body, at, &mut info.defs, &mut |v| {
                    n += 1;
                    f(v)
                })?;
                info.messages += n;
            }
            OP_METADATA => {
                let mut c = Cur::new(&body, at, "Metadata");
                let name = c.string("name")?;
                let map = c.string_map("metadata")?;
                if info.metadata.len() < 1024 {
                    info.metadata.push((name, map));
                }
            }
            OP_ATTACHMENT => {
                let mut c = Cur::new(&body, at, "Attachment");
                c.u64("log_time")?;
                c.u64("create_time")?;
                c.string("name")?;
                c.string("media_type")?;
                c.bytes_u64("data")?;
                c.u32("crc")?;
            }
            OP_DATA_END if end == End::DataSection => return Ok(()),
            // Indexes, statistics, summary offsets and unknown records are not needed to
            // read messages; their lengths were checked above.
            _ => {}
        }
        first = false;
    }
}

/// The summary section of a file (from the footer).
#[derive(Debug, Clone, Default)]
pub struct Summary {
    pub defs: Defs,
    /// Per channel id, from the Statistics record.
    pub channel_message_counts: BTreeMap<u16, u64>,
    pub message_count: u64,
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub has_statistics: bool,
    /// Compressions named by the chunk indexes.
    pub chunk_compressions: Vec<String>,
    pub chunk_count: u64,
}

/// Reads the summary section via the footer. `Ok(None)`: the file has no summary (or no
/// footer: a writer that was killed).
pub fn read_summary(path: &Path) -> std::result::Result<Option<Summary>, StreamError> {
    let mut file = File::open(path).map_err(StreamError::Io)?;
    let len = file.metadata().map_err(StreamError::Io)?.len();
    summary_from(&mut file, len).map_err(StreamError::Format)
}

fn summary_from(file: &mut File, len: u64) -> R<Option<Summary>> {
    const TAIL: u64 = 9 + 20 + 8;
    let mut magic = [0u8; 8];
    if len < 8 {
        return fail(0, "not an MCAP file (shorter than the magic)");
    }
    let seek = |file: &mut File, to: u64| -> R<()> {
        file.seek(SeekFrom::Start(to))
            .map(|_| ())
            .or_else(|e| fail(to, format!("seek: {e}")))
    };
    read_exact(file, &mut magic, 0, "the magic")?;
    if &magic != MAGIC {
        return fail(0, "not an MCAP file (bad magic)");
    }
    if len < 8 + TAIL {
        return Ok(None);
    }
    let footer_at = len - TAIL;
    seek(file, footer_at)?;
    let mut tail = [0u8; TAIL as usize];
    read_exact(file, &mut tail, footer_at, "the footer")?;
    if &tail[29..] != MAGIC || tail[0] != OP_FOOTER || tail[1..9] != 20u64.to_le_bytes() {
        return Ok(None);
    }
    let mut c = Cur::new(&tail[9..29], footer_at, "Footer");
    let summary_start = c.u64("summary_start")?;
    if summary_start == 0 {
        return Ok(None);
    }
    if summary_start < 8 || summary_start > footer_at {
        return fail(
            footer_at,
            format!("Footer: summary start {summary_start} lies outside the file"),
        );
    }
    seek(file, summary_start)?;
    let mut r = BufReader::with_capacity(64 * 1024, file);
    let mut s = Summary::default();
    let mut pos = summary_start;
    while pos < footer_at {
        let at = pos;
        if footer_at - pos < 9 {
            return fail(at, "summary section ends inside a record header");
        }
        let mut head = [0u8; 9];
        read_exact(&mut r, &mut head, at, "a record header")?;
        pos += 9;
        let op = head[0];
        let mut l = [0u8; 8];
        l.copy_from_slice(&head[1..]);
        let rec_len = u64::from_le_bytes(l);
        let body = read_body(&mut r, rec_len, footer_at - pos, at, op_name(op))?;
        pos += rec_len;
        match op {
            OP_SCHEMA => s.defs.add_schema(parse_schema(&body, at)?, at)?,
            OP_CHANNEL => s.defs.add_channel(parse_channel(&body, at)?, at)?,
            OP_STATISTICS => {
                let mut c = Cur::new(&body, at, "Statistics");
                s.message_count = c.u64("message_count")?;
                c.u16("schema_count")?;
                c.u32("channel_count")?;
                c.u32("attachment_count")?;
                c.u32("metadata_count")?;
                c.u32("chunk_count")?;
                s.message_start_time = c.u64("message_start_time")?;
                s.message_end_time = c.u64("message_end_time")?;
                let counts = c.bytes_u32("channel_message_counts")?;
                if counts.len() % 10 != 0 {
                    return fail(
                        at,
                        "Statistics: channel_message_counts is not a whole number of entries",
                    );
                }
                let mut cc = Cur::new(counts, at, "Statistics");
                while cc.left() > 0 {
                    let id = cc.u16("channel id")?;
                    let n = cc.u64("count")?;
                    s.channel_message_counts.insert(id, n);
                }
                s.has_statistics = true;
            }
            OP_CHUNK_INDEX => {
                let mut c = Cur::new(&body, at, "ChunkIndex");
                c.bytes(32, "times and offsets")?;
                c.bytes_u32("message_index_offsets")?;
                c.u64("message_index_length")?;
                let compression = c.string("compression")?;
                s.chunk_count += 1;
                if !s.chunk_compressions.contains(&compression) {
                    s.chunk_compressions.push(compression);
                }
            }
            OP_FOOTER | OP_HEADER | OP_MESSAGE | OP_CHUNK => {
                return fail(at, format!("{} record in the summary section", op_name(op)))
            }
            _ => {}
        }
    }
    Ok(Some(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_length_near_u64_max_is_an_error_not_a_wrap() {
        let mut f = MAGIC.to_vec();
        f.push(OP_HEADER);
        f.extend_from_slice(&(u64::MAX - 3).to_le_bytes());
        f.extend_from_slice(&[0; 16]);
        let mut info = StreamInfo::default();
        let e = stream_from(
            &mut &f[..],
            f.len() as u64,
            End::Complete,
            &mut info,
            &mut |_| Ok(()),
        )
        .unwrap_err();
        assert!(e.message.contains("exceeds the"), "{e}");
    }

    #[test]
    fn a_lying_uncompressed_size_is_an_error() {
        let data = zstd::encode_all(&b"hello"[..], 1).unwrap();
        let e = decompress("zstd", &data, 1 << 20, 0).unwrap_err();
        assert!(e.message.contains("declares"), "{e}");
        let e = decompress("zstd", &data, 2, 0).unwrap_err();
        assert!(e.message.contains("more than"), "{e}");
        assert_eq!(decompress("zstd", &data, 5, 0).unwrap(), b"hello");
    }
}
