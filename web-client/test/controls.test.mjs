// SPDX-License-Identifier: Apache-2.0
// Unit tests of what the controls show and of window/level (node --test, compiled modules).
import { test } from "node:test";
import assert from "node:assert/strict";
import { CT_WINDOWS, autoWindow, controlsOfScene, dragToWindow, isCt, plainError, roundWindow, windowOfTf } from "../public/js/controls.js";

test("a transfer function's window is its own where set, else its opacity points' span", () => {
  assert.deepEqual(windowOfTf({ opacity: [[-100, 0], [50, 0.2], [300, 1]], window: null }), { width: 400, level: 100 });
  assert.deepEqual(windowOfTf({ opacity: [[0, 0], [1, 1]], window: { width: 80, level: 40 } }), { width: 80, level: 40 });
  assert.equal(windowOfTf({ opacity: [[5, 0]] }), null);
  assert.equal(windowOfTf(null), null);
});

test("the automatic window spans the 1st to the 99th percentile, MR without its background bin", () => {
  // 100 bins over [0, 100]: bin 0 holds the air (ignored for MR), bins 10..89 one voxel each.
  const bins = Array.from({ length: 100 }, (_, i) => (i === 0 ? 1e6 : i >= 10 && i < 90 ? 1 : 0));
  const mr = autoWindow({ units: "", range: [0, 100], histogram: { bins, lo: 0, hi: 100 } });
  // 80 voxels: the 1 % point is the first voxel's bin (starts at 10), the 99 % point ends bin 89 (90).
  assert.deepEqual(mr, { width: 80, level: 50 });
  // For CT the lowest bin counts: nearly every voxel is in it.
  const ct = autoWindow({ units: "HU", range: [0, 100], histogram: { bins, lo: 0, hi: 100 } });
  assert.ok(ct.width < 10, JSON.stringify(ct));
  // No histogram: the whole range.
  assert.deepEqual(autoWindow({ units: "", range: [-10, 30], histogram: null }), { width: 40, level: 10 });
});

test("CT windows are offered for CT only, with the usual values", () => {
  assert.ok(isCt({ units: "HU" }) && !isCt({ units: "" }) && !isCt(null));
  const by = Object.fromEntries(CT_WINDOWS.map((w) => [w.name, [w.width, w.level]]));
  assert.deepEqual(by["Brain"], [80, 40]);
  assert.deepEqual(by["Lung"], [1500, -600]);
  assert.deepEqual(Object.keys(by), ["Brain", "Soft tissue", "Abdomen", "Lung", "Bone"]);
});

test("the window drag: right widens by a factor, down raises the level by the width per view height", () => {
  const w = dragToWindow({ width: 400, level: 40 }, 0, 300, 600, [-1000, 3000]);
  assert.deepEqual(w, { width: 400, level: 240 });
  const wider = dragToWindow({ width: 400, level: 40 }, 100, 0, 600, [-1000, 3000]);
  assert.ok(Math.abs(wider.width - 400 * Math.exp(0.5)) < 1e-9);
  const back = dragToWindow(wider, -100, 0, 600, [-1000, 3000]);
  assert.ok(Math.abs(back.width - 400) < 1e-9);
  // Never below a thousandth of the range, never a level far outside it.
  assert.equal(dragToWindow({ width: 10, level: 0 }, -1e6, 0, 600, [0, 1000]).width, 1);
  assert.equal(dragToWindow({ width: 10, level: 0 }, 0, 1e9, 600, [0, 1000]).level, 2000);
});

test("the fields round to the digits the range needs", () => {
  assert.deepEqual(roundWindow({ width: 400.123456, level: 40.987654 }, [-1024, 3071]), { width: 400, level: 41 });
  assert.deepEqual(roundWindow({ width: 0.123456, level: 0.5 }, [0, 1]), { width: 0.123, level: 0.5 });
});

test("every control's value comes from the scene document", () => {
  const scene = {
    transfer_function: { name: "CT-Muscle", opacity: [[-500, 0], [500, 1]], window: null },
    layout: { distance: 0.35, view: 2, spacing: 3, return: 4, progress: 1 },
    quality: { preset: "high" },
    context: { opacity: 0.25 },
  };
  assert.deepEqual(controlsOfScene(scene), {
    preset: "CT-Muscle", window: { width: 1000, level: 0 }, progress: 1, distance: 0.35, view: 2, spacing: 3, ret: 4, still: "high",
    context: 0.25,
  });
  // No cut (no layout): the server's defaults; an edited transfer function is "custom".
  const plain = controlsOfScene({ transfer_function: { name: "edited", opacity: [[0, 0], [1, 1]] }, quality: { preset: "standard" } });
  assert.equal(plain.preset, "custom");
  assert.deepEqual([plain.progress, plain.distance, plain.view, plain.spacing, plain.ret, plain.context], [0, 0.5, 0, 1, 1, 0]);
});

test("errors read in plain words by code, the server's text kept as the detail", () => {
  const noCut = plainError("invalid", "parts", "no cut (send cut first)");
  assert.match(noCut.text, /^Cut the volume first/);
  assert.equal(noCut.detail, "parts: no cut (send cut first)");
  assert.match(plainError("invalid", "cut.labels", "no label map given").text, /no label map/);
  assert.match(plainError("volume", "name", "x.nii: not found").text, /could not be opened/);
  assert.match(plainError("rate_limited", "message", "over 200 requests/s").text, /Too many/);
  assert.equal(plainError(undefined, undefined, "connection closed").text, "connection closed");
  for (const code of ["invalid", "volume", "pacs", "rate_limited", "unavailable", "render", "encode", "internal"])
    assert.ok(!/[a-z_]+\.[a-z_]+:/.test(plainError(code, "a.b", "a.b: raw").text), code); // no field paths in the words
});
