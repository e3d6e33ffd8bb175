#!/usr/bin/env node
// Independent MCAP validity checker.
//
// Why this exists: netrobot's MCAP recordings must be readable by other tools
// (Foxglove, the mcap CLI, ROS 2 rosbag2), not only by our own Python reader.
// This script reads files with the official TypeScript reader `@mcap/core`,
// which shares no code with the Python `mcap` package, so a file that passes
// here is valid by a second, independent implementation.
//
// Usage: node check_mcap.mjs [--stream] FILE.mcap [FILE2.mcap ...]
//   default   McapIndexedReader: needs the summary/index; verifies the summary
//             CRC and every chunk CRC while iterating all messages.
//   --stream  McapStreamReader: reads records front to back (works for files
//             without a summary section); verifies chunk CRCs.
// Prints one JSON line per file; exits 1 if any file is invalid.
import { open } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress as zstdDecompress } from "fzstd";
import lz4 from "lz4js";

const decompressHandlers = {
  zstd: (buf, size) => zstdDecompress(buf, new Uint8Array(Number(size))),
  lz4: (buf, size) => lz4.decompress(buf, Number(size)),
};

const mapToObject = (m) => Object.fromEntries(m ?? []);

// Accumulates what both reading modes report.
function newSummary() {
  return {
    header: undefined, schemas: new Map(), channels: new Map(), metadata: [],
    statistics: undefined, counts: new Map(), messageCount: 0,
    startTime: undefined, endTime: undefined, compressions: new Set(),
  };
}

function addMessage(s, msg) {
  if (!s.channels.has(msg.channelId)) {
    throw new Error(`message on unknown channel ${msg.channelId}`);
  }
  s.messageCount += 1;
  s.counts.set(msg.channelId, (s.counts.get(msg.channelId) ?? 0) + 1);
  if (s.startTime === undefined || msg.logTime < s.startTime) s.startTime = msg.logTime;
  if (s.endTime === undefined || msg.logTime > s.endTime) s.endTime = msg.logTime;
}

async function readIndexed(fh, s) {
  const readable = {
    size: async () => BigInt((await fh.stat()).size),
    read: async (offset, length) => {
      const buf = new Uint8Array(Number(length));
      const { bytesRead } = await fh.read(buf, 0, buf.length, Number(offset));
      if (bytesRead !== buf.length) throw new Error(`short read at offset ${offset}`);
      return buf;
    },
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  s.header = reader.header;
  s.statistics = reader.statistics;
  for (const [id, schema] of reader.schemasById) s.schemas.set(id, schema);
  for (const [id, channel] of reader.channelsById) s.channels.set(id, channel);
  for (const ci of reader.chunkIndexes) s.compressions.add(ci.compression);
  for await (const m of reader.readMetadata()) s.metadata.push(m);
  for await (const msg of reader.readMessages({ validateCrcs: true })) addMessage(s, msg);
}

async function readStream(fh, s) {
  const reader = new McapStreamReader({ includeChunks: true, decompressHandlers, validateCrcs: true });
  const handle = (rec) => {
    switch (rec.type) {
      case "Header": s.header = rec; break;
      case "Schema": s.schemas.set(rec.id, rec); break;
      case "Channel": s.channels.set(rec.id, rec); break;
      case "Chunk": s.compressions.add(rec.compression); break;
      case "Metadata": s.metadata.push(rec); break;
      case "Statistics": s.statistics = rec; break;
      case "Message": addMessage(s, rec); break;
    }
  };
  for await (const data of fh.createReadStream({ highWaterMark: 1 << 20, autoClose: false })) {
    reader.append(data);
    for (let rec; (rec = reader.nextRecord()); ) handle(rec);
  }
  if (!reader.done()) throw new Error(`truncated: stream ended before footer (${reader.bytesRemaining()} bytes unparsed)`);
}

function report(file, s) {
  const out = {
    file, ok: true,
    profile: s.header?.profile, library: s.header?.library,
    messageCount: s.messageCount,
    statisticsMessageCount: s.statistics ? s.statistics.messageCount.toString() : null,
    channels: [...s.channels.values()].map((c) => ({
      id: c.id, topic: c.topic, messageEncoding: c.messageEncoding,
      schemaName: s.schemas.get(c.schemaId)?.name ?? null,
      schemaEncoding: s.schemas.get(c.schemaId)?.encoding ?? null,
      count: s.counts.get(c.id) ?? 0, metadata: mapToObject(c.metadata),
    })),
    schemas: [...s.schemas.values()].map((sc) => ({
      id: sc.id, name: sc.name, encoding: sc.encoding, dataLength: sc.data.byteLength,
    })),
    metadata: s.metadata.map((m) => ({ name: m.name, metadata: mapToObject(m.metadata) })),
    startTime: s.startTime?.toString() ?? null,
    endTime: s.endTime?.toString() ?? null,
    chunkCompressions: [...s.compressions],
  };
  // Other tools trust the summary statistics; they must agree with the data.
  if (s.statistics && s.statistics.messageCount !== BigInt(s.messageCount)) {
    throw new Error(`statistics messageCount ${s.statistics.messageCount} != ${s.messageCount} messages read; messages outside indexed chunks are invisible to indexed readers`);
  }
  for (const [id, n] of s.statistics?.channelMessageCounts ?? []) {
    if (n !== BigInt(s.counts.get(id) ?? 0)) {
      throw new Error(`statistics count for channel ${id} is ${n}, read ${s.counts.get(id) ?? 0}`);
    }
  }
  return out;
}

const args = process.argv.slice(2);
const stream = args.includes("--stream");
const files = args.filter((a) => a !== "--stream");
if (files.length === 0) {
  console.error("usage: node check_mcap.mjs [--stream] FILE.mcap [FILE2.mcap ...]");
  process.exit(2);
}
let failed = false;
for (const file of files) {
  let fh;
  try {
    fh = await open(file, "r");
    const s = newSummary();
    await (stream ? readStream(fh, s) : readIndexed(fh, s));
    console.log(JSON.stringify(report(file, s)));
  } catch (err) {
    failed = true;
    console.log(JSON.stringify({ file, ok: false, error: String(err?.message ?? err) }));
  } finally {
    await fh?.close();
  }
}
process.exit(failed ? 1 : 0);
