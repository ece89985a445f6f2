// SPDX-License-Identifier: Apache-2.0
// Unit tests of the client's pure logic (node --test), on the compiled modules.
import { test } from "node:test";
import assert from "node:assert/strict";
import {
  dragToOrbit, dragToPan, wheelToZoom, pinchToZoom, backoffMs, Coalescer, filterParts, partsOfScene, movePoint,
  addPoint, removePoint, histogramBars, FrameStats, planeFromLine, orientationLetters, orientationLabels,
  newSessionKey, moveDelayMs, SESSION_PARAM, cubeFaces, STANDARD_VIEWS, measureClick, measuredMm, formatMm, exportSizes, volumeMenus,
} from "../public/js/state.js";

test("a drag of half the view's height turns 180 degrees, against the pointer", () => {
  assert.deepEqual(dragToOrbit(300, 0, 600), { azimuth: -180, elevation: 0 });
  assert.deepEqual(dragToOrbit(0, -150, 600), { azimuth: -0, elevation: -90 });
  assert.equal(dragToOrbit(1e6, 0, 10).azimuth, -360); // clamped to the protocol's range
});

test("pan follows the pointer in view heights, y up", () => {
  assert.deepEqual(dragToPan(60, 30, 600), { dx: 0.1, dy: -0.05 });
});

test("zoom factors: wheel up zooms in, pinch is the distance ratio, both in range", () => {
  assert.ok(wheelToZoom(-100) > 1 && wheelToZoom(100) < 1);
  assert.ok(Math.abs(wheelToZoom(100) * wheelToZoom(-100) - 1) < 1e-12);
  assert.equal(pinchToZoom(100, 200), 2);
  assert.equal(pinchToZoom(0, 200), 1);
  assert.equal(wheelToZoom(-1e9), 1000);
});

test("reconnect backoff doubles from 250 ms to 8 s, jitter at most 20 %", () => {
  assert.deepEqual([0, 1, 2, 3, 4, 5, 6, 20].map((a) => backoffMs(a, 0)), [250, 500, 1000, 2000, 4000, 8000, 8000, 8000]);
  assert.equal(backoffMs(0, 0.999), 300);
});

test("session keys are base64url of their bytes, within the server's character set", () => {
  // Independent expectation: Node's own base64url encoder.
  for (const n of [1, 2, 3, 16, 17]) {
    const bytes = Uint8Array.from({ length: n }, (_, i) => (i * 97 + 13) & 255);
    assert.equal(newSessionKey(bytes), Buffer.from(bytes).toString("base64url"));
  }
  assert.equal(newSessionKey(new Uint8Array([255, 255, 255])), "____");
  assert.match(newSessionKey(new Uint8Array(16).fill(251)), /^[A-Za-z0-9_-]{22}$/);
  assert.equal(SESSION_PARAM, "session");
});

test("a draining session moves within the first quarter of its time, 0.2 to 2 s", () => {
  assert.equal(moveDelayMs(20, 0), 200);
  assert.equal(moveDelayMs(20, 1), 2000);
  assert.equal(moveDelayMs(4, 1), 1000);
  assert.equal(moveDelayMs(0, 1), 200); // no time given: soon anyway
});

test("pointer moves between frames coalesce into one request", () => {
  const c = new Coalescer();
  assert.equal(c.take(), null);
  c.add(3, 1);
  c.add(-1, 4);
  assert.deepEqual(c.take(), { dx: 2, dy: 5 });
  assert.equal(c.take(), null);
});

test("parts come from part_names of a live cut, or from explicit parts; search by name or label", () => {
  const live = partsOfScene({ parts: [{ part: 0, visible: true }], part_names: [{ name: "label 37", labels: [37] }, { name: "label 4", labels: [4] }] });
  assert.deepEqual(live.map((p) => p.name), ["label 37", "label 4"]);
  assert.deepEqual(filterParts(live, "37").map((p) => p.part), [0]);
  assert.deepEqual(filterParts(live, "LABEL 4").map((p) => p.part), [1]);
  assert.deepEqual(filterParts(live, "  ").length, 2);
  assert.deepEqual(partsOfScene({ parts: [{ name: "slab 1" }] })[0].name, "slab 1");
  assert.deepEqual(partsOfScene(null), []);
});

test("opacity points keep their order and ranges", () => {
  const pts = [[0, 0], [50, 0.5], [100, 1]];
  assert.deepEqual(movePoint(pts, 1, 150, 2, 0, 100), [[0, 0], [100, 1], [100, 1]]);
  assert.deepEqual(movePoint(pts, 0, -50, -1, 0, 100)[0], [0, 0]);
  assert.deepEqual(addPoint(pts, 25, 0.25).map((p) => p[0]), [0, 25, 50, 100]);
  assert.equal(removePoint(pts, 1).length, 2);
  assert.equal(removePoint([[0, 0], [1, 1]], 0).length, 2); // never fewer than two
});

test("histogram bars are log-scaled to [0, 1]", () => {
  const b = histogramBars([0, 9, 99, 999]);
  assert.equal(b[0], 0);
  assert.equal(b[3], 1);
  assert.ok(Math.abs(b[1] - Math.log(10) / Math.log(1000)) < 1e-12);
});

test("frame statistics over the last second", () => {
  const s = new FrameStats();
  for (let t = 0; t < 2000; t += 100) s.add(t, 1000);
  assert.equal(s.fps(1950), 10);
  assert.equal(s.bytesPerSecond(1950), 10000);
});

test("a vertical line through the middle of a front view cuts the sagittal plane", () => {
  // Camera in front (anterior, -y in LPS) looking at the origin, head up (+z).
  const cam = { position: [0, -500, 0], focal_point: [0, 0, 0], view_up: [0, 0, 1], fov_y_deg: 30, projection: "perspective" };
  const p = planeFromLine(cam, 400, 400, [200, 50], [200, 350]);
  assert.ok(p);
  assert.ok(Math.abs(Math.abs(p.normal.x) - 1) < 1e-9, JSON.stringify(p));
  assert.ok(Math.abs(p.point.x) < 1e-9);
  const o = planeFromLine({ ...cam, projection: "orthographic", parallel_scale: 100 }, 400, 400, [300, 0], [300, 400]);
  assert.ok(Math.abs(Math.abs(o.normal.x) - 1) < 1e-9);
  assert.ok(Math.abs(o.point.x - 50) < 1e-9 || Math.abs(o.point.x + 50) < 1e-9, JSON.stringify(o)); // half-way to the edge
  assert.equal(planeFromLine(cam, 400, 400, [10, 10], [11, 11]), null); // too short to say
});

test("orientation letters: LPS directions by size, oblique ones in two or three letters", () => {
  // The anterior view: the screen's right is the patient's left, up is superior.
  assert.deepEqual(orientationLabels({ right: [1, 0, 0], up: [0, 0, 1] }), { right: "L", left: "R", top: "S", bottom: "I" });
  // From the patient's left (after an orbit of 90 degrees, a left lateral view): anterior on the left.
  assert.deepEqual(orientationLabels({ right: [0, 1, 0], up: [0, 0, 1] }), { right: "P", left: "A", top: "S", bottom: "I" });
  assert.equal(orientationLetters([0.7, -0.7, 0.1]), "LA"); // 45 degrees; the small z left out
  assert.equal(orientationLetters([0.5, 0.4, -0.77]), "ILP");
  assert.equal(orientationLetters([0, 0, 0]), "");
});

test("the orientation cube shows the faces turned to the viewer, the nearest last", () => {
  // From the front, head up: only the anterior face, a square about the centre.
  const front = cubeFaces({ right: [1, 0, 0], up: [0, 0, 1], forward: [0, 1, 0] });
  assert.deepEqual(front.map((f) => f.label), ["A"]);
  assert.deepEqual(front[0].centre.map((v) => Math.abs(v)), [0, 0]);
  for (const [x, y] of front[0].corners) assert.ok(Math.abs(Math.abs(x) - 0.55) < 1e-12 && Math.abs(Math.abs(y) - 0.55) < 1e-12);
  // 45 degrees toward the patient's left, looking down 30 degrees: anterior, left and superior
  // faces; the anterior and left equally turned, the top less.
  const c = Math.cos(Math.PI / 6), s = Math.sin(Math.PI / 6), h = Math.SQRT1_2;
  const forward = [-h * c, h * c, -s];
  const right = [h, h, 0];
  const up = [right[1] * forward[2] - right[2] * forward[1], right[2] * forward[0] - right[0] * forward[2], right[0] * forward[1] - right[1] * forward[0]];
  const oblique = cubeFaces({ right, up, forward });
  assert.deepEqual(oblique.map((f) => f.label).sort(), ["A", "L", "S"]);
  assert.equal(oblique[0].label, "S"); // the least turned, painted first
  assert.ok(Math.abs(oblique.find((f) => f.label === "A").facing - h * c) < 1e-12);
});

test("the six standard views are the orbit angles SCENE.md gives", () => {
  const by = Object.fromEntries(STANDARD_VIEWS.map((v) => [v.id, [v.azimuth, v.elevation]]));
  assert.deepEqual(by, { A: [0, 0], P: [180, 0], L: [90, 0], R: [-90, 0], S: [0, 90], I: [0, -90] });
});

test("a measurement: two clicks give the distance between their points, a third starts again", () => {
  const p = (x, point) => ({ at: [x, 0.5], point });
  let m = { a: null, b: null };
  m = measureClick(m, p(0.2, [0, 0, 0]));
  assert.equal(measuredMm(m), null);
  m = measureClick(m, p(0.8, [3, 4, 12]));
  assert.equal(measuredMm(m), 13); // the 3-4-12 box's diagonal
  m = measureClick(m, p(0.5, [1, 1, 1]));
  assert.deepEqual([m.a.at, m.b], [[0.5, 0.5], null]);
  assert.equal(formatMm(0.4242), "0.42 mm");
  assert.equal(formatMm(23.44), "23.4 mm");
  assert.equal(formatMm(123.4), "123 mm");
});

test("image export sizes: the view's times 1 to 4, within 8192 a side and the server's pixel limit", () => {
  assert.deepEqual(exportSizes(950, 800, 2796202).map((o) => [o.width, o.height]), [[950, 800]]); // 2x: 3.04 M pixels
  assert.deepEqual(exportSizes(950, 800, 8e6).map((o) => [o.width, o.height]), [[950, 800], [1900, 1600], [2850, 2400]]);
  assert.equal(exportSizes(950, 800, 8e6)[1].label, "1900×1600 (2×)");
  assert.deepEqual(exportSizes(3000, 2000, 1e9).map((o) => o.width), [3000, 6000]); // 9000 > 8192
  assert.deepEqual(exportSizes(4000, 3000, 1000).map((o) => o.width), [4000]); // the view's own, always
});

test("the volume menus: images first, atlases under their own heading; label maps first for labels", () => {
  const m = volumeMenus([
    { name: "aal.nii.gz", bytes: 185905, kind: "labels" }, { name: "ch2.nii.gz", bytes: 3276442, kind: "volume" },
    { name: "phantom:128", bytes: 0, kind: "volume" }, { name: "old.nrrd", bytes: 2048 },
  ]);
  assert.deepEqual(m.volumes.map((g) => [g.label, g.items.map((i) => i.value)]),
    [["Images", ["ch2.nii.gz", "old.nrrd"]], ["Label maps", ["aal.nii.gz"]], ["Phantoms", ["phantom:128"]]]);
  assert.deepEqual(m.labels.map((g) => [g.label, g.items.map((i) => i.value)]),
    [["Label maps", ["aal.nii.gz"]], ["Other images", ["ch2.nii.gz", "old.nrrd"]]]);
  assert.equal(m.volumes[0].items[0].text, "ch2.nii.gz — 3.1 MB");
  assert.equal(m.volumes[2].items[0].text, "phantom:128");
  const d = volumeMenus([{ name: "study1?series=1.2.3", bytes: 3 << 20, kind: "volume", modality: "CT", description: "Abdomen 5mm", slices: 120 }]);
  assert.equal(d.volumes[0].items[0].text, "study1 · CT · Abdomen 5mm · 120 slices — 3.0 MB");
  assert.equal(d.volumes[0].items[0].value, "study1?series=1.2.3");
  // Series grouped by study, each study's heading its date and description; other images after.
  const s = volumeMenus([
    { name: "a", bytes: 1, kind: "volume", modality: "CT", study: { uid: "1.1", date: "20010101", description: "" } },
    { name: "ch2.nii.gz", bytes: 1, kind: "volume" },
    { name: "b?series=2.1", bytes: 1, kind: "volume", modality: "CT", study: { uid: "1.2", date: "19950903", description: "HEAD" } },
    { name: "b?series=2.2", bytes: 1, kind: "volume", modality: "MR", study: { uid: "1.2", date: "19950903", description: "HEAD" } },
    { name: "c", bytes: 1, kind: "volume", modality: "US", study: { uid: "1.3", date: "", description: "" } },
  ]);
  assert.deepEqual(s.volumes.map((g) => [g.label, g.items.map((i) => i.value)]),
    [["Study 2001-01-01", ["a"]], ["Study 1995-09-03 · HEAD", ["b?series=2.1", "b?series=2.2"]], ["Study (no date)", ["c"]], ["Images", ["ch2.nii.gz"]]]);
});
