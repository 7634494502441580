//! Structure-aware mutants of MCAP files and `metadata.yaml`.
//!
//! The mutator knows the record layout (opcode, u64 length, body) at the top level and inside
//! chunks, and the field layout of chunk headers and of the records whose length prefixes
//! matter; everything else is plain bytes. Edits inside a chunk are re-compressed with the
//! chunk's own compression and a recomputed CRC and sizes, so that they pass the container
//! checks and reach the schema and CDR decoders.

use crate::Rng;

/// A record located in a buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rec {
    /// Offset of the opcode byte.
    pub off: usize,
    pub op: u8,
    /// Body length as stored.
    pub len: u64,
}

impl Rec {
    pub fn body(&self) -> usize {
        self.off + 9
    }
    pub fn end(&self) -> usize {
        self.body() + self.len as usize
    }
}

/// The records of `buf[start..]` as far as they are consistent.
pub fn scan(buf: &[u8], start: usize) -> Vec<Rec> {
    let mut out = Vec::new();
    let mut pos = start;
    while pos + 9 <= buf.len() {
        let op = buf[pos];
        let len = u64_at(buf, pos + 1);
        if len > (buf.len() - pos - 9) as u64 {
            break;
        }
        out.push(Rec { off: pos, op, len });
        pos += 9 + len as usize;
    }
    out
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}

fn put_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

/// A chunk's parsed header: where its fields are, relative to the buffer.
#[derive(Debug, Clone)]
pub struct ChunkLayout {
    pub rec: Rec,
    pub size_at: usize,
    pub crc_at: usize,
    pub compression_at: usize,
    pub compression: String,
    pub records_len_at: usize,
    pub records_at: usize,
    pub records_len: usize,
}

pub fn chunk_layout(buf: &[u8], rec: Rec) -> Option<ChunkLayout> {
    let b = rec.body();
    if rec.op != 0x06 || rec.len < 40 {
        return None;
    }
    let clen = u32_at(buf, b + 28) as usize;
    let rl_at = b + 32 + clen;
    if rl_at + 8 > rec.end() {
        return None;
    }
    let compression = String::from_utf8(buf[b + 32..b + 32 + clen].to_vec()).ok()?;
    let records_len = u64_at(buf, rl_at);
    if records_len > (rec.end() - rl_at - 8) as u64 {
        return None;
    }
    Some(ChunkLayout {
        rec,
        size_at: b + 16,
        crc_at: b + 24,
        compression_at: b + 28,
        compression,
        records_len_at: rl_at,
        records_at: rl_at + 8,
        records_len: records_len as usize,
    })
}

fn decompress(compression: &str, data: &[u8], size: usize) -> Option<Vec<u8>> {
    use std::io::Read;
    match compression {
        "" => Some(data.to_vec()),
        "zstd" => zstd::decode_all(data).ok(),
        "lz4" => {
            let mut out = Vec::with_capacity(size.min(64 << 20));
            lz4::Decoder::new(data).ok()?.read_to_end(&mut out).ok()?;
            Some(out)
        }
        _ => None,
    }
}

fn compress(compression: &str, data: &[u8]) -> Option<Vec<u8>> {
    use std::io::Write;
    match compression {
        "" => Some(data.to_vec()),
        "zstd" => zstd::encode_all(data, 1).ok(),
        "lz4" => {
            let mut e = lz4::EncoderBuilder::new().build(Vec::new()).ok()?;
            e.write_all(data).ok()?;
            let (out, res) = e.finish();
            res.ok()?;
            Some(out)
        }
        _ => None,
    }
}

/// Replaces a chunk's records with `inner` (re-compressed, sizes and CRC recomputed).
fn rebuild_chunk(buf: &[u8], c: &ChunkLayout, inner: &[u8], keep_crc: bool) -> Option<Vec<u8>> {
    let packed = compress(&c.compression, inner)?;
    let mut body = buf[c.rec.body()..c.records_len_at].to_vec();
    put_u64(&mut body, 16, inner.len() as u64);
    if !keep_crc {
        put_u32(&mut body, 24, crc32fast::hash(inner));
    }
    body.extend_from_slice(&(packed.len() as u64).to_le_bytes());
    body.extend_from_slice(&packed);
    let mut out = buf[..c.rec.off].to_vec();
    out.push(0x06);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(&buf[c.rec.end()..]);
    Some(out)
}

const HUGE_U64: [u64; 9] = [
    u64::MAX,
    u64::MAX - 8,
    u64::MAX - 30,
    1 << 63,
    1 << 40,
    0x7FFF_FFFF_FFFF_FFFF,
    0xFFFF_FFFF,
    1 << 31,
    0,
];
const HUGE_U32: [u32; 6] = [u32::MAX, u32::MAX - 3, 1 << 31, 1 << 24, 0x10000, 0];

/// Schema texts that must be refused or decoded within bounds.
pub const HOSTILE_SCHEMAS: [&str; 7] = [
    "float64[4000000000] x\n",
    "uint8[4294967295] data\n",
    "Self next\n================================================================================\nMSG: pkg/Self\nSelf next\n",
    "int32[0][0] x\n",
    "string<=99999999999999 s\n",
    "pkg/A a\n",
    "MSG: \n====\n",
];

/// One mutation of an MCAP file, chosen by `rng`. Returns the name of the mutation.
pub fn mutate_mcap(buf: &mut Vec<u8>, rng: &mut Rng) -> &'static str {
    let recs = scan(buf, 8);
    let chunks: Vec<ChunkLayout> = recs.iter().filter_map(|r| chunk_layout(buf, *r)).collect();
    match rng.below(12) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                if !buf.is_empty() {
                    let i = rng.below(buf.len());
                    buf[i] ^= 1 << rng.below(8);
                }
            }
            "bit flips"
        }
        1 => {
            let cut = match rng.pick(&recs) {
                Some(r) if rng.chance(50) => (r.off + rng.below(18)).min(buf.len()),
                _ => rng.below(buf.len() + 1),
            };
            buf.truncate(cut);
            "truncation"
        }
        2 => {
            if let Some(r) = rng.pick(&recs).copied() {
                let v = if rng.chance(20) {
                    r.len + 1 + rng.below(16) as u64
                } else {
                    HUGE_U64[rng.below(HUGE_U64.len())]
                };
                put_u64(buf, r.off + 1, v);
            }
            "huge record length"
        }
        3 => {
            // A u32 length prefix of a string/bytes field: the first one in the body of a
            // Header, Schema, Channel, Metadata, Attachment or Statistics record.
            let cands: Vec<(usize, usize)> = recs
                .iter()
                .filter_map(|r| {
                    let at = match r.op {
                        0x01 | 0x0C => r.body(),
                        0x03 | 0x04 => r.body() + 2 + 2 * usize::from(r.op == 0x04),
                        0x09 => r.body() + 16,
                        0x0B => r.body() + 42,
                        0x08 => r.body() + 32,
                        _ => return None,
                    };
                    (at + 4 <= r.end()).then_some((at, r.op as usize))
                })
                .collect();
            if let Some(&(at, _)) = rng.pick(&cands) {
                put_u32(buf, at, HUGE_U32[rng.below(HUGE_U32.len())]);
            }
            "huge string length"
        }
        4 => {
            if let Some(r) = rng.pick(&recs).copied() {
                let copy = buf[r.off..r.end()].to_vec();
                let at = if rng.chance(50) {
                    r.end()
                } else {
                    rng.pick(&recs).map_or(r.end(), |o| o.off)
                };
                buf.splice(at..at, copy);
            }
            "duplicated record"
        }
        5 => {
            if let Some(r) = rng.pick(&recs).copied() {
                buf.drain(r.off..r.end());
            }
            "deleted record"
        }
        6 => {
            let Some(c) = rng.pick(&chunks).cloned() else {
                return "chunk header (no chunk)";
            };
            match rng.below(5) {
                0 => put_u64(buf, c.size_at, HUGE_U64[rng.below(HUGE_U64.len())]),
                1 => {
                    let s = u64_at(buf, c.size_at);
                    put_u64(
                        buf,
                        c.size_at,
                        s.wrapping_add(rng.below(3) as u64).wrapping_sub(1),
                    );
                }
                2 => put_u32(buf, c.crc_at, rng.next_u64() as u32),
                3 => put_u64(buf, c.records_len_at, HUGE_U64[rng.below(HUGE_U64.len())]),
                _ => {
                    // Another compression name of the same length, or a length field lie.
                    let names: [&[u8]; 4] = [b"zstd", b"lz4\0", b"xz00", b"none"];
                    if c.compression.len() == 4 {
                        let n = names[rng.below(names.len())];
                        buf[c.compression_at + 4..c.compression_at + 8].copy_from_slice(n);
                    } else {
                        put_u32(buf, c.compression_at, HUGE_U32[rng.below(HUGE_U32.len())]);
                    }
                }
            }
            "chunk header"
        }
        7..=9 => {
            let Some(c) = rng.pick(&chunks).cloned() else {
                return "chunk inner (no chunk)";
            };
            let packed = &buf[c.records_at..c.records_at + c.records_len];
            let size = u64_at(buf, c.size_at) as usize;
            let Some(mut inner) = decompress(&c.compression, packed, size) else {
                return "chunk inner (undecodable)";
            };
            let what = mutate_chunk_records(&mut inner, rng);
            if let Some(out) = rebuild_chunk(buf, &c, &inner, rng.chance(5)) {
                *buf = out;
            }
            what
        }
        10 => {
            // Footer: summary offsets anywhere.
            if buf.len() >= 37 {
                let f = buf.len() - 37;
                if buf[f] == 0x02 {
                    let v = if rng.chance(50) {
                        rng.below(buf.len()) as u64
                    } else {
                        HUGE_U64[rng.below(HUGE_U64.len())]
                    };
                    put_u64(buf, f + 9 + 8 * rng.below(2), v);
                }
            }
            "footer offsets"
        }
        _ => {
            // Splice: a random range copied over another place.
            if buf.len() > 16 {
                let a = rng.below(buf.len());
                let n = 1 + rng.below(64.min(buf.len() - a));
                let piece = buf[a..a + n].to_vec();
                let b = rng.below(buf.len() - n + 1);
                buf[b..b + n].copy_from_slice(&piece);
            }
            "splice"
        }
    }
}

/// A mutation of the decompressed records of a chunk.
fn mutate_chunk_records(inner: &mut Vec<u8>, rng: &mut Rng) -> &'static str {
    let recs = scan(inner, 0);
    let msgs: Vec<Rec> = recs.iter().filter(|r| r.op == 0x05).copied().collect();
    match rng.below(7) {
        0 => {
            // CDR payload: flip bytes.
            if let Some(m) = rng.pick(&msgs) {
                let data = m.body() + 22;
                for _ in 0..1 + rng.below(4) {
                    if data < m.end() {
                        let i = data + rng.below(m.end() - data);
                        inner[i] ^= 1 << rng.below(8);
                    }
                }
            }
            "CDR payload bytes"
        }
        1 => {
            // CDR payload: a 4-aligned u32 (a length or count) made huge.
            if let Some(m) = rng.pick(&msgs) {
                let data = m.body() + 22;
                let words = (m.end().saturating_sub(data + 4)) / 4;
                if words > 0 {
                    let at = data + 4 + 4 * rng.below(words);
                    if at + 4 <= m.end() {
                        put_u32(inner, at, HUGE_U32[rng.below(HUGE_U32.len())]);
                    }
                }
            }
            "CDR length field"
        }
        2 => {
            // CDR payload truncated (the record shrinks with it).
            if let Some(m) = rng.pick(&msgs).copied() {
                let data_len = m.len as usize - 22;
                if data_len > 0 {
                    let cut = rng.below(data_len);
                    inner.drain(m.body() + 22 + cut..m.end());
                    put_u64(inner, m.off + 1, (22 + cut) as u64);
                }
            }
            "CDR payload truncated"
        }
        3 => {
            // A hostile schema text.
            if let Some(s) = recs.iter().find(|r| r.op == 0x03).copied() {
                let b = s.body();
                let name_len = u32_at(inner, b + 2) as usize;
                let enc_at = b + 6 + name_len;
                let enc_len = u32_at(inner, enc_at) as usize;
                let data_at = enc_at + 4 + enc_len;
                let text = HOSTILE_SCHEMAS[rng.below(HOSTILE_SCHEMAS.len())].as_bytes();
                let mut body = inner[b..data_at].to_vec();
                body.extend_from_slice(&(text.len() as u32).to_le_bytes());
                body.extend_from_slice(text);
                let mut rec = vec![0x03];
                rec.extend_from_slice(&(body.len() as u64).to_le_bytes());
                rec.extend_from_slice(&body);
                inner.splice(s.off..s.end(), rec);
            }
            "hostile schema"
        }
        4 => {
            if let Some(r) = rng.pick(&recs).copied() {
                put_u64(inner, r.off + 1, HUGE_U64[rng.below(HUGE_U64.len())]);
            }
            "inner record length"
        }
        5 => {
            if let Some(r) = rng.pick(&recs).copied() {
                if rng.chance(50) {
                    inner.drain(r.off..r.end());
                } else {
                    let copy = inner[r.off..r.end()].to_vec();
                    inner.splice(r.end()..r.end(), copy);
                }
            }
            "inner record deleted or duplicated"
        }
        _ => {
            for _ in 0..1 + rng.below(8) {
                if !inner.is_empty() {
                    let i = rng.below(inner.len());
                    inner[i] ^= 1 << rng.below(8);
                }
            }
            "inner bit flips"
        }
    }
}

/// A mutation of a `metadata.yaml` text.
pub fn mutate_metadata(yaml: &str, file_name: &str, rng: &mut Rng) -> (String, &'static str) {
    let replace_paths = |to: &str| yaml.replace(&format!(" {file_name}"), &format!(" {to}"));
    match rng.below(9) {
        0 => (replace_paths("../../../etc/passwd"), "path with .."),
        1 => (replace_paths("/etc/passwd"), "absolute path"),
        2 => {
            let mut out = String::new();
            let mut skip = false;
            for line in yaml.lines() {
                let t = line.trim_start();
                if t.starts_with("relative_file_paths:") {
                    out += &line.replace("relative_file_paths:", "relative_file_paths: []");
                    out += "\n";
                    skip = true;
                    continue;
                }
                if skip && t.starts_with("- ") && !t.starts_with("- path") {
                    continue;
                }
                skip = false;
                out += line;
                out += "\n";
            }
            (out, "no files")
        }
        3 => (replace_paths("missing_0.mcap"), "missing file"),
        4 => {
            let mut b = yaml.as_bytes().to_vec();
            for _ in 0..1 + rng.below(8) {
                if !b.is_empty() {
                    let i = rng.below(b.len());
                    b[i] = YAML_BYTES[rng.below(YAML_BYTES.len())];
                }
            }
            (String::from_utf8_lossy(&b).to_string(), "yaml bytes")
        }
        5 => {
            let cut = rng.below(yaml.len() + 1);
            let cut = (0..=cut).rev().find(|&c| yaml.is_char_boundary(c)).unwrap_or(0);
            (yaml[..cut].to_string(), "yaml truncated")
        }
        6 => (
            yaml.replacen(
                "message_count: ",
                "message_count: 99999999999999999999999",
                1,
            ),
            "yaml huge number",
        ),
        7 => (
            format!("a: &a [{}]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b]\nd: [*c,*c,*c,*c,*c,*c,*c,*c]\n{yaml}", "x,".repeat(64)),
            "yaml alias bomb",
        ),
        _ => (
            format!("{}{yaml}", "[".repeat(10_000)),
            "yaml deep nesting",
        ),
    }
}

/// Bytes that matter to the parsers.
const YAML_BYTES: &[u8] = b"[]{}:-&*!|>'\"%@`#,\n \t0~";
