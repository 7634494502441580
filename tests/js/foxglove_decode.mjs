// Decodes every message of an MCAP file the way Foxglove does (@mcap/core indexed reader,
// @foxglove/rosmsg schema parser, @foxglove/rosmsg2-serialization CDR reader, and
// @mcap/support's zstd/lz4/bz2 chunk decompressors, as Foxglove loads them) and prints one
// JSON object: per-topic counts, decode errors, and a few decoded samples.
// Usage: node foxglove_decode.mjs FILE.mcap [--layout LAYOUT.json]
import { readFile, open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const file = process.argv[2];
const fh = await open(file, "r");
const size = (await fh.stat()).size;
const readable = {
  size: async () => BigInt(size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await fh.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const decompressHandlers = await loadDecompressHandlers();
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
const readers = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  readers.set(id, { topic: ch.topic, type: schema.name, reader: new MessageReader(defs) });
}
const counts = {};
const errors = [];
const samples = {};
const last = {};
// Every payload's FNV-1a hash per topic, in order: compared with the other readers.
const hashes = {};
for await (const msg of reader.readMessages()) {
  const r = readers.get(msg.channelId);
  let h = 0x811c9dc5;
  for (const b of msg.data) h = Math.imul(h ^ b, 0x01000193) >>> 0;
  (hashes[r.topic] ??= []).push(h);
  try {
    const value = r.reader.readMessage(msg.data);
    counts[r.topic] = (counts[r.topic] ?? 0) + 1;
    if (!(r.topic in samples)) samples[r.topic] = value;
    last[r.topic] = value;
  } catch (e) {
    errors.push(`${r.topic}: ${e}`);
  }
}
await fh.close();
const json = (k, v) => (typeof v === "bigint" ? v.toString() : v instanceof Float64Array ? Array.from(v) : v);
const compressions = [...new Set([...reader.chunkIndexes].map((c) => c.compression))];
console.log(JSON.stringify({ counts, errors, samples, last, compressions, hashes, profile: reader.header.profile }, json));
