// Reads an itzdem run log with @mcap/core (the MCAP reader of the web viewers), decodes every
// message with protobufjs types built from the FileDescriptorSets embedded in the log (no
// generated code), and checks that at each /particles frame the latest /viz/cracks message
// (log time at or before the frame's) is one entity holding every crack logged up to the
// frame's step: a LINE_LIST segment per crack, tensile (red) and shear (blue) in log order,
// centred on the crack. Prints a JSON summary; exits 1 with the reason on the first mismatch.
//
//   node tests/js/check_log.mjs run.mcap
import { McapIndexedReader } from "@mcap/core";
import { decompress } from "fzstd";
import { open } from "node:fs/promises";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";

function fail(msg) {
  console.error(`check_log: ${msg}`);
  process.exit(1);
}

/** @mcap/core's IReadable over a file handle. */
async function readable(path) {
  const fh = await open(path, "r");
  const { size } = await fh.stat();
  return {
    fh,
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buf = new Uint8Array(Number(length));
      await fh.read(buf, 0, buf.length, Number(offset));
      return buf;
    },
  };
}

/** A decoder per schema id, from the schema's own FileDescriptorSet. */
function decoders(reader) {
  const out = new Map();
  for (const [id, schema] of reader.schemasById) {
    if (schema.encoding !== "protobuf") fail(`schema ${schema.name}: encoding ${schema.encoding}`);
    const fds = descriptor.FileDescriptorSet.decode(schema.data);
    const type = protobuf.Root.fromDescriptor(fds).lookupType(schema.name);
    out.set(id, (data) => type.toObject(type.decode(data), { longs: Number, defaults: true }));
  }
  return out;
}

const near = (a, b) => Math.abs(a - b) <= 1e-9 * Math.max(1, Math.abs(b));

/** Checks one /viz/cracks scene against the cracks logged so far. */
function checkScene(scene, cracks, step) {
  if (scene.entities.length !== 1) fail(`step ${step}: ${scene.entities.length} entities`);
  const e = scene.entities[0];
  if (e.id !== "cracks") fail(`step ${step}: entity id ${e.id}`);
  const drawn = { tensile: [], shear: [] };
  for (const line of e.lines) {
    if (line.type !== 2) fail(`step ${step}: line type ${line.type}, expected LINE_LIST`);
    const pts = line.points;
    const mode = line.color.r > 0.5 ? "tensile" : "shear";
    for (let k = 0; k + 1 < pts.length; k += 2) {
      drawn[mode].push([(pts[k].x + pts[k + 1].x) / 2, (pts[k].y + pts[k + 1].y) / 2]);
    }
  }
  const logged = { tensile: [], shear: [] };
  for (const c of cracks) logged[c.mode === 2 ? "shear" : "tensile"].push(c);
  for (const mode of ["tensile", "shear"]) {
    const [d, l] = [drawn[mode], logged[mode]];
    if (d.length !== l.length) {
      fail(`step ${step}: ${d.length} ${mode} segments drawn, ${l.length} ${mode} cracks logged`);
    }
    d.forEach(([x, y], k) => {
      if (!near(x, l[k].x) || !near(y, l[k].y)) fail(`step ${step}: ${mode} crack ${k} not at its segment`);
    });
  }
}

async function main() {
  const path = process.argv[2];
  if (!path) fail("usage: node check_log.mjs LOG");
  const r = await readable(path);
  const reader = await McapIndexedReader.Initialize({
    readable: r,
    decompressHandlers: { zstd: (buf) => decompress(buf) },
  });
  const decode = decoders(reader);
  const topicOf = new Map([...reader.channelsById].map(([id, c]) => [id, c]));
  const cracks = [];
  const counts = {};
  let scene = null;
  let frames = 0;
  let pendingFrame = null;
  // Messages in log-time order, as a viewer plays them; a frame is checked once every message
  // of its log time has been seen (its /viz/cracks message shares the frame's log time).
  const settle = () => {
    if (pendingFrame === null) return;
    if (scene === null) fail(`step ${pendingFrame.step}: no /viz/cracks message yet`);
    checkScene(scene, cracks.filter((c) => c.step <= pendingFrame.step), pendingFrame.step);
    frames += 1;
    pendingFrame = null;
  };
  for await (const m of reader.readMessages()) {
    const ch = topicOf.get(m.channelId);
    if (pendingFrame !== null && m.logTime > pendingFrame.logTime) settle();
    counts[ch.topic] = (counts[ch.topic] ?? 0) + 1;
    const msg = decode.get(ch.schemaId)(m.data);
    if (ch.topic === "/cracks") cracks.push(msg);
    else if (ch.topic === "/viz/cracks") scene = msg;
    else if (ch.topic === "/particles") {
      settle();
      pendingFrame = { step: msg.step, logTime: m.logTime };
    }
  }
  settle();
  await r.fh.close();
  if (frames === 0) fail("no /particles frame");
  console.log(JSON.stringify({ frames, cracks: cracks.length, counts }));
}

main().catch((e) => fail(e.stack ?? String(e)));
