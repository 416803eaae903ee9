// Writes the MCAP fixtures under tests/data/foreign/ts/ with @mcap/core, the TypeScript reference writer,
// across its layout options, plus expected.json: what each file holds, per topic.
//
//   cd tools/ts_mcap && npm ci && node gen.mjs ../../tests/data/foreign/ts
//
// Output is deterministic (fixed stamps and payloads), so a rerun rewrites the same bytes.
import { mkdirSync, writeFileSync } from "node:fs";
import { join } from "node:path";

import { McapWriter } from "@mcap/core";
import * as zstd from "@foxglove/wasm-zstd";
import lz4 from "lz4js";

const CORE_VERSION = "2.2.2"; // keep equal to package.json's pin
const START_NS = 1_700_000_000_000_000_000n;
const PERIOD_NS = 33_333_333n; // 30 Hz
const FRAMES = 10;

// An 8x8 grey JPEG (OpenCV, quality 50): whole SOI..EOI, so slice keeps it untouched.
const JPEG = Buffer.from(
  "/9j/4AAQSkZJRgABAQAAAQABAAD/2wBDABALDA4MChAODQ4SERATGCgaGBYWGDEjJR0oOjM9PDkzODdASFxOQERXRTc4UG1RV19iZ2hnPk1xeXBkeFxlZ2P/" +
    "wAALCAAIAAgBAREA/8QAHwAAAQUBAQEBAQEAAAAAAAAAAAECAwQFBgcICQoL/8QAtRAAAgEDAwIEAwUFBAQAAAF9AQIDAAQRBRIhMUEGE1FhByJxFDKBkaEI" +
    "I0KxwRVS0fAkM2JyggkKFhcYGRolJicoKSo0NTY3ODk6Q0RFRkdISUpTVFVWV1hZWmNkZWZnaGlqc3R1dnd4eXqDhIWGh4iJipKTlJWWl5iZmqKjpKWmp6ip" +
    "qrKztLW2t7i5usLDxMXGx8jJytLT1NXW19jZ2uHi4+Tl5ufo6erx8vP09fb3+Pn6/9oACAEBAAA/AEg8Hf8ATP8ASv/Z",
  "base64",
);

const SEP = "=".repeat(80);
const HEADER_DEFS = `MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n${SEP}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n`;
const IMAGE_DEF = `std_msgs/Header header\nstring format\nuint8[] data\n${SEP}\n${HEADER_DEFS}`;
const TWIST_DEF =
  `std_msgs/Header header\ngeometry_msgs/Twist twist\n${SEP}\n${HEADER_DEFS}${SEP}\n` +
  `MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n${SEP}\n` +
  `MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n`;

/** Little-endian CDR (ROS 2's XCDR1), aligned from after the 4-byte encapsulation header. */
class Cdr {
  constructor() {
    this.bytes = [0x00, 0x01, 0x00, 0x00];
  }
  align(n) {
    while ((this.bytes.length - 4) % n) this.bytes.push(0);
  }
  u32(v) {
    this.align(4);
    const b = Buffer.alloc(4);
    b.writeUInt32LE(v);
    this.bytes.push(...b);
  }
  f64(v) {
    this.align(8);
    const b = Buffer.alloc(8);
    b.writeDoubleLE(v);
    this.bytes.push(...b);
  }
  string(s) {
    this.u32(s.length + 1);
    this.bytes.push(...Buffer.from(s), 0);
  }
  header(stampNs, frameId) {
    this.u32(Number(stampNs / 1_000_000_000n)); // int32 sec; positive here
    this.u32(Number(stampNs % 1_000_000_000n));
    this.string(frameId);
  }
  done() {
    return Uint8Array.from(this.bytes);
  }
}

function compressedImage(stampNs) {
  const c = new Cdr();
  c.header(stampNs, "cam");
  c.string("jpeg");
  c.u32(JPEG.length);
  c.bytes.push(...JPEG);
  return c.done();
}

function twistStamped(stampNs, k) {
  const c = new Cdr();
  c.header(stampNs, "tool0");
  for (const v of [0.01 * k, -0.005 * k, 0.002, 0, 0.1, -0.01 * k]) c.f64(v);
  return c.done();
}

/** The messages every layout writes: [topic, stampNs, data]. Log time is the stamp unless shuffled. */
function messages() {
  const out = [];
  for (let k = 0; k < FRAMES; k++) {
    const t = START_NS + BigInt(k) * PERIOD_NS;
    out.push(["/cam/image", t, compressedImage(t)]);
    out.push(["/cmd_vel", t, twistStamped(t, k)]);
    if (k % 2 === 0) out.push(["/points", t, new TextEncoder().encode(JSON.stringify({ k, x: k * 0.5 }))]);
    if (k % 3 === 0) out.push(["/raw", t, Uint8Array.from([k, k + 1, k + 2])]);
  }
  return out;
}

/** Registers the four topics (the last one schemaless) and returns topic -> channel id. */
async function register(writer) {
  const enc = new TextEncoder();
  const image = await writer.registerSchema({
    name: "sensor_msgs/msg/CompressedImage",
    encoding: "ros2msg",
    data: enc.encode(IMAGE_DEF),
  });
  const twist = await writer.registerSchema({
    name: "geometry_msgs/msg/TwistStamped",
    encoding: "ros2msg",
    data: enc.encode(TWIST_DEF),
  });
  const point = await writer.registerSchema({
    name: "demo.Point",
    encoding: "jsonschema",
    data: enc.encode('{"type": "object"}'),
  });
  const qos = new Map([["offered_qos_profiles", ""]]);
  const ids = {};
  ids["/cam/image"] = await writer.registerChannel({ topic: "/cam/image", schemaId: image, messageEncoding: "cdr", metadata: qos });
  ids["/cmd_vel"] = await writer.registerChannel({ topic: "/cmd_vel", schemaId: twist, messageEncoding: "cdr", metadata: qos });
  ids["/points"] = await writer.registerChannel({ topic: "/points", schemaId: point, messageEncoding: "json", metadata: new Map() });
  ids["/raw"] = await writer.registerChannel({ topic: "/raw", schemaId: 0, messageEncoding: "raw", metadata: new Map() });
  return ids;
}

const COMPRESSORS = {
  zstd: (data) => ({ compression: "zstd", compressedData: zstd.compress(data, 3) }),
  lz4: (data) => ({ compression: "lz4", compressedData: lz4.compress(data) }),
};
const NO_SUMMARY = {
  useStatistics: false,
  useSummaryOffsets: false,
  repeatSchemas: false,
  repeatChannels: false,
  useAttachmentIndex: false,
  useMetadataIndex: false,
  useChunkIndex: false,
  useMessageIndex: false,
};

// name -> [writer options, content]: "standard", "shuffled" (log times out of order), "unused" (plus a
// channel with no messages, which then exists only in the summary), "extras" (metadata and an
// attachment too) or "empty" (no messages).
const LAYOUTS = {
  "chunked-zstd": [{ compression: "zstd" }, "standard"],
  "chunked-lz4": [{ compression: "lz4" }, "standard"],
  "chunked-none": [{}, "standard"],
  "chunked-zstd-small-chunks": [{ compression: "zstd", chunkSize: 256 }, "standard"],
  "chunked-no-chunk-index": [{ compression: "lz4", useChunkIndex: false }, "standard"],
  "chunked-no-message-index": [{ compression: "zstd", useMessageIndex: false, chunkSize: 512 }, "standard"],
  "chunked-no-statistics-no-offsets": [{ useStatistics: false, useSummaryOffsets: false }, "standard"],
  "chunked-no-summary": [{ ...NO_SUMMARY, compression: "zstd", chunkSize: 512 }, "standard"],
  // The summary has a chunk index (and statistics) but no schemas or channels: those live only inside
  // the chunk where each channel is first used, so a reader must open chunks to learn them.
  "chunk-index-channels-only-in-chunks": [
    { compression: "lz4", chunkSize: 300, repeatSchemas: false, repeatChannels: false },
    "standard",
  ],
  "schemas-repeated-channels-not": [{ compression: "zstd", repeatChannels: false }, "standard"],
  "unchunked": [{ useChunks: false }, "standard"],
  "unchunked-no-summary": [{ ...NO_SUMMARY, useChunks: false }, "standard"],
  "out-of-order-chunked": [{ compression: "zstd", chunkSize: 400 }, "shuffled"],
  "out-of-order-unchunked": [{ useChunks: false }, "shuffled"],
  "unused-channel-in-summary": [{ compression: "zstd" }, "unused"],
  "metadata-and-attachment": [{ compression: "lz4", chunkSize: 1024, startChannelId: 7 }, "extras"],
  "empty-header-footer": [{ ...NO_SUMMARY }, "empty"],
  "empty-with-summary": [{}, "empty"],
};

class MemoryWritable {
  constructor() {
    this.parts = [];
    this.size = 0n;
  }
  position() {
    return this.size;
  }
  async write(buffer) {
    this.parts.push(Buffer.from(buffer));
    this.size += BigInt(buffer.byteLength);
  }
}

/** Writes one layout; returns its expected.json entry. */
async function writeLayout(options, content) {
  const writable = new MemoryWritable();
  const { compression, ...rest } = options;
  const writer = new McapWriter({ writable, ...rest, compressChunk: compression && COMPRESSORS[compression] });
  await writer.start({ profile: "ros2", library: `@mcap/core ${CORE_VERSION}` });
  const topics = {};
  let images = 0;
  if (content !== "empty") {
    const ids = await register(writer);
    let msgs = messages();
    if (content === "shuffled") {
      // Deterministic out-of-order log times (header stamps stay true): every third message is logged five
      // periods late, the others one period early.
      msgs = msgs.map(([topic, t, data], i) => [topic, i % 3 === 0 ? t + 5n * PERIOD_NS : t - PERIOD_NS, data]);
    }
    if (content === "extras") {
      await writer.addMetadata({ name: "site", metadata: new Map([["robot", "ts-arm"]]) });
    }
    for (const [i, [topic, t, data]] of msgs.entries()) {
      await writer.addMessage({ channelId: ids[topic], sequence: i, logTime: t, publishTime: t, data });
      topics[topic] = (topics[topic] ?? 0) + 1;
      if (topic === "/cam/image") images++;
      if (content === "extras" && i === 7) {
        await writer.addAttachment({
          name: "calib.json",
          mediaType: "application/json",
          logTime: t,
          createTime: t,
          data: new TextEncoder().encode('{"fx": 100}'),
        });
      }
    }
    if (content === "unused") {
      const schema = await writer.registerSchema({ name: "demo.Unused", encoding: "jsonschema", data: new Uint8Array() });
      await writer.registerChannel({ topic: "/unused", schemaId: schema, messageEncoding: "json", metadata: new Map() });
      topics["/unused"] = 0;
    }
  }
  await writer.end();
  return { bytes: Buffer.concat(writable.parts), entry: { options, topics, images } };
}

async function main() {
  const outDir = process.argv[2];
  if (!outDir) {
    console.error("usage: node gen.mjs OUT_DIR");
    process.exit(2);
  }
  await zstd.isLoaded;
  mkdirSync(outDir, { recursive: true });
  const expected = { writer: `@mcap/core ${CORE_VERSION}`, files: {} };
  for (const [name, [options, content]] of Object.entries(LAYOUTS)) {
    const { bytes, entry } = await writeLayout(options, content);
    writeFileSync(join(outDir, `${name}.mcap`), bytes);
    expected.files[`${name}.mcap`] = { content, ...entry };
  }
  writeFileSync(join(outDir, "expected.json"), JSON.stringify(expected, null, 2) + "\n");
  console.log(`wrote ${Object.keys(LAYOUTS).length} files to ${outDir}`);
}

await main();
