// SPDX-License-Identifier: Apache-2.0
import { test } from "node:test";
import assert from "node:assert/strict";
import { parseFrameHeader, frameJpeg, Requests, ServerError, ProtocolError } from "../public/js/protocol.js";

// A header as PROTOCOL.md lays it out, byte by byte.
function header({ frame = 7, last = 41, flags = 3 } = {}) {
  const b = new ArrayBuffer(64 + 3);
  const v = new DataView(b);
  [0x43, 0x41, 0x57, 0x46].forEach((c, i) => v.setUint8(i, c));
  v.setUint16(4, 1, true);
  v.setUint16(6, flags, true);
  v.setBigUint64(8, BigInt(frame), true);
  v.setBigInt64(16, BigInt(last), true);
  v.setBigUint64(24, 123456789n, true);
  v.setUint32(32, 10, true);
  v.setUint32(36, 2010, true);
  v.setUint32(40, 2500, true);
  v.setUint32(44, 2600, true);
  v.setUint16(48, 1024, true);
  v.setUint16(50, 768, true);
  v.setUint8(52, 75);
  v.setUint8(53, 50);
  v.setUint8(54, 1);
  new Uint8Array(b, 64).set([0xff, 0xd8, 0xff]);
  return b;
}

test("frame headers decode field by field", () => {
  const h = parseFrameHeader(header());
  assert.deepEqual(h, {
    version: 1, still: true, applied: true, exported: false, png: false, preview: false, refined: false, pass: 1, frame: 7, lastCommand: 41, receivedUs: 123456789, renderStartUs: 10,
    renderEndUs: 2010, encodeEndUs: 2500, sendUs: 2600, width: 1024, height: 768, jpegQuality: 75, resolutionPercent: 50,
  });
  assert.equal(parseFrameHeader(header({ last: -1, flags: 0 })).lastCommand, -1);
  const e = parseFrameHeader(header({ flags: 1 | 2 | 4 | 8 }));
  assert.deepEqual([e.still, e.exported, e.png], [true, true, true]); // a PNG export
  assert.deepEqual([parseFrameHeader(header({ flags: 1 | 2 | 4 })).png, parseFrameHeader(header({ flags: 3 })).exported], [false, false]);
  const p = parseFrameHeader(header({ flags: 2 | 16 })); // a preview: a draft, the still follows
  assert.deepEqual([p.preview, p.still, p.exported], [true, false, false]);
  assert.equal(parseFrameHeader(header({ flags: 1 | 2 })).preview, false);
  assert.equal(parseFrameHeader(header({ flags: 1 | 2 | 32 })).refined, true); // a still's refinement
  assert.deepEqual([...frameJpeg(header())], [0xff, 0xd8, 0xff]);
});

test("bad frames are refused", () => {
  assert.throws(() => parseFrameHeader(new ArrayBuffer(10)), ProtocolError);
  const b = header();
  new DataView(b).setUint8(0, 0);
  assert.throws(() => parseFrameHeader(b), /magic/);
  const c = header();
  new DataView(c).setUint16(4, 2, true);
  assert.throws(() => parseFrameHeader(c), /version/);
});

test("requests are numbered and settled by their replies", async () => {
  const out = [];
  const r = new Requests((t) => out.push(JSON.parse(t)), () => 0);
  const a = r.request("zoom", { factor: 2 });
  const b = r.request("pan", { dx: 9 });
  assert.deepEqual(out, [{ id: 1, type: "zoom", factor: 2 }, { id: 2, type: "pan", dx: 9 }]);
  r.handle(JSON.stringify({ type: "error", id: 2, code: "invalid", field: "pan.dx", message: "must be in [-100, 100]" }));
  r.handle(JSON.stringify({ type: "ack", id: 1, result: { ok: 1 } }));
  assert.deepEqual(await a, { ok: 1 });
  await assert.rejects(b, (e) => e instanceof ServerError && e.reply.field === "pan.dx");
  assert.equal(r.handle(JSON.stringify({ type: "event", event: "loading", body: {} })).event, "loading");
  const c = r.request("render_still");
  r.failAll("closed");
  await assert.rejects(c, /closed/);
  assert.equal(r.waiting, 0);
});
