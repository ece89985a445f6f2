// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The client's pure logic: pointer gestures to camera requests, reconnect backoff, the scene
// kept for restore, label search, transfer-function points, the statistics of the overlay, and
// the patient-orientation labels.

export interface Vec3 {
  x: number;
  y: number;
  z: number;
}

// Degrees of orbit per CSS pixel of drag: half the view's height turns the volume 180 degrees.
export function dragToOrbit(dx: number, dy: number, viewHeight: number): { azimuth: number; elevation: number } {
  const k = 360 / Math.max(1, viewHeight);
  return { azimuth: clamp(-dx * k, -360, 360), elevation: clamp(dy * k, -180, 180) };
}

// Pan in view heights: the scene follows the pointer (PROTOCOL.md: +x right, +y up).
export function dragToPan(dx: number, dy: number, viewHeight: number): { dx: number; dy: number } {
  const h = Math.max(1, viewHeight);
  return { dx: clamp(dx / h, -100, 100), dy: clamp(-dy / h, -100, 100) };
}

// Zoom factor of a wheel step or a vertical right-drag (> 1 moves closer).
export function wheelToZoom(deltaY: number): number {
  return clamp(Math.exp(-deltaY * 0.0015), 0.001, 1000);
}
export function dragToZoom(dy: number): number {
  return clamp(Math.exp(-dy * 0.01), 0.001, 1000);
}
export function pinchToZoom(before: number, after: number): number {
  if (!(before > 0) || !(after > 0)) return 1;
  return clamp(after / before, 0.001, 1000);
}

// Reconnect delays: 250 ms doubling to at most 8 s, with up to 20 % jitter (random in [0, 1)).
// The query parameter of the session key (gateways hash on it; PROTOCOL.md) and a new key from
// random bytes: base64url, no padding (within the server's A-Z a-z 0-9 - _).
export const SESSION_PARAM = "session";
export function newSessionKey(bytes: Uint8Array): string {
  const abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  let out = "";
  for (let i = 0; i < bytes.length; i += 3) {
    const n = (bytes[i] << 16) | ((bytes[i + 1] ?? 0) << 8) | (bytes[i + 2] ?? 0);
    const chars = Math.min(4, Math.ceil(((bytes.length - i) * 8) / 6));
    for (let k = 0; k < chars; k++) out += abc[(n >> (18 - 6 * k)) & 63];
  }
  return out;
}

// When to move after a `draining` event giving `seconds`: not at once (the gateway must first see
// the server is not ready), spread over the first quarter of the time, at most 2 s; ms.
export function moveDelayMs(seconds: number, random = 0): number {
  const hi = Math.max(0.2, Math.min(2, seconds / 4));
  return Math.round(1000 * (0.2 + (hi - 0.2) * random));
}

export function backoffMs(attempt: number, random = 0): number {
  const base = Math.min(8000, 250 * 2 ** Math.max(0, Math.min(attempt, 10)));
  return Math.round(base * (1 + 0.2 * random));
}

// Accumulates pointer moves between animation frames so one request carries them all.
export class Coalescer {
  private ax = 0;
  private ay = 0;
  add(dx: number, dy: number): void {
    this.ax += dx;
    this.ay += dy;
  }
  take(): { dx: number; dy: number } | null {
    if (this.ax === 0 && this.ay === 0) return null;
    const r = { dx: this.ax, dy: this.ay };
    this.ax = this.ay = 0;
    return r;
  }
}

export interface LabelEntry {
  part: number;
  name: string;
  labels: number[];
}

// Case-insensitive search over part names and label numbers ("37", "label 4", "hippo").
export function filterParts(parts: LabelEntry[], query: string): LabelEntry[] {
  const q = query.trim().toLowerCase();
  if (!q) return parts;
  return parts.filter((p) => p.name.toLowerCase().includes(q) || p.labels.some((l) => String(l) === q));
}

// The parts of a get_scene result as list entries (a live cut lists them in part_names; explicit
// parts carry their own names).
export function partsOfScene(scene: any): LabelEntry[] {
  const parts = Array.isArray(scene?.part_names) ? scene.part_names : Array.isArray(scene?.parts) ? scene.parts : [];
  return parts.map((p: any, i: number) => ({ part: i, name: String(p.name ?? `part ${i}`), labels: Array.isArray(p.labels) ? p.labels : [] }));
}

// Opacity control points of a transfer function: [value, alpha], ascending by value.
export type OpacityPoints = [number, number][];

// Moves point i to (value, alpha), keeping the order (a point cannot pass its neighbours) and the
// ranges (alpha in [0, 1], value in [lo, hi]).
export function movePoint(points: OpacityPoints, i: number, value: number, alpha: number, lo: number, hi: number): OpacityPoints {
  const out = points.map((p) => [p[0], p[1]] as [number, number]);
  const left = i > 0 ? out[i - 1][0] : lo;
  const right = i < out.length - 1 ? out[i + 1][0] : hi;
  out[i] = [clamp(value, left, right), clamp(alpha, 0, 1)];
  return out;
}
export function addPoint(points: OpacityPoints, value: number, alpha: number): OpacityPoints {
  const out = points.map((p) => [p[0], p[1]] as [number, number]);
  out.push([value, clamp(alpha, 0, 1)]);
  out.sort((a, b) => a[0] - b[0]);
  return out;
}
export function removePoint(points: OpacityPoints, i: number): OpacityPoints {
  if (points.length <= 2) return points.slice(); // a transfer function keeps at least two
  return points.filter((_, k) => k !== i);
}

// Histogram bins to bar heights in [0, 1], log-scaled (a CT's air would flatten everything else).
export function histogramBars(bins: number[]): number[] {
  const logs = bins.map((b) => Math.log1p(Math.max(0, b)));
  const top = Math.max(1e-12, ...logs);
  return logs.map((l) => l / top);
}

// A rolling one-second window of frames for the overlay: fps, bytes per second, latency.
export class FrameStats {
  private times: number[] = [];
  private bytes: number[] = [];
  latencyMs: number | null = null;
  add(now: number, size: number): void {
    this.times.push(now);
    this.bytes.push(size);
    while (this.times.length && now - this.times[0] > 1000) {
      this.times.shift();
      this.bytes.shift();
    }
  }
  fps(now: number): number {
    return this.times.filter((t) => now - t <= 1000).length;
  }
  bytesPerSecond(now: number): number {
    let s = 0;
    this.times.forEach((t, i) => {
      if (now - t <= 1000) s += this.bytes[i];
    });
    return s;
  }
}

export function formatBytesPerSecond(b: number): string {
  if (b >= 1e6) return `${(b / 1e6).toFixed(1)} MB/s`;
  if (b >= 1e3) return `${(b / 1e3).toFixed(0)} kB/s`;
  return `${b.toFixed(0)} B/s`;
}

// The plane a line dragged across the view cuts: it holds the eye's rays through both ends of the
// line. Ends in CSS pixels; the camera as in a get_scene document (position, focal_point, view_up,
// fov_y_deg or parallel_scale, projection). Returns point and normal in patient mm, or null for a
// line too short to say.
export function planeFromLine(camera: any, width: number, height: number, a: [number, number], b: [number, number]): { point: Vec3; normal: Vec3 } | null {
  if (Math.hypot(b[0] - a[0], b[1] - a[1]) < 4) return null;
  const pos = vec(camera.position), focal = vec(camera.focal_point), upHint = vec(camera.view_up);
  const f = normalize(sub(focal, pos));
  const r = normalize(cross(f, upHint));
  const u = cross(r, f);
  const aspect = width / height;
  const ortho = camera.projection === "orthographic";
  const tanY = Math.tan(((camera.fov_y_deg ?? 30) * Math.PI) / 360);
  const half = camera.parallel_scale ?? 100;
  const ray = (p: [number, number]) => {
    const sx = (2 * p[0]) / width - 1, sy = 1 - (2 * p[1]) / height;
    if (ortho) return { o: add(pos, add(scale(r, sx * half * aspect), scale(u, sy * half))), d: f };
    return { o: pos, d: normalize(add(f, add(scale(r, sx * tanY * aspect), scale(u, sy * tanY)))) };
  };
  const ra = ray(a), rb = ray(b);
  // Both rays lie in the plane: its normal is across them (orthographic: across the line and f).
  const n = ortho ? cross(sub(rb.o, ra.o), f) : cross(ra.d, rb.d);
  if (Math.hypot(n.x, n.y, n.z) < 1e-12) return null;
  // Through the point of the line nearest the focal point.
  const mid = ortho ? add(scale(add(ra.o, rb.o), 0.5), scale(f, dot(sub(focal, pos), f))) : focal;
  const nn = normalize(n);
  const point = sub(mid, scale(nn, dot(sub(mid, ra.o), nn)));
  return { point, normal: nn };
}

function vec(a: any): Vec3 {
  return Array.isArray(a) ? { x: +a[0], y: +a[1], z: +a[2] } : { x: 0, y: 0, z: 0 };
}
function add(a: Vec3, b: Vec3): Vec3 {
  return { x: a.x + b.x, y: a.y + b.y, z: a.z + b.z };
}
function sub(a: Vec3, b: Vec3): Vec3 {
  return { x: a.x - b.x, y: a.y - b.y, z: a.z - b.z };
}
function scale(a: Vec3, k: number): Vec3 {
  return { x: a.x * k, y: a.y * k, z: a.z * k };
}
function dot(a: Vec3, b: Vec3): number {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
function cross(a: Vec3, b: Vec3): Vec3 {
  return { x: a.y * b.z - a.z * b.y, y: a.z * b.x - a.x * b.z, z: a.x * b.y - a.y * b.x };
}
function normalize(a: Vec3): Vec3 {
  const l = Math.hypot(a.x, a.y, a.z) || 1;
  return scale(a, 1 / l);
}
export function clamp(v: number, lo: number, hi: number): number {
  return Math.min(hi, Math.max(lo, v));
}

// The patient direction a screen direction points to, as radiologists label a view's edges:
// LPS components (+x left, +y posterior, +z superior) by size, each that is at least 0.3 of the
// whole named (L/R, P/A, S/I), so an oblique view reads "LA" or "SIR".
export function orientationLetters(d: number[]): string {
  const names: [string, string][] = [["L", "R"], ["P", "A"], ["S", "I"]];
  const len = Math.hypot(d[0], d[1], d[2]);
  if (!(len > 0)) return "";
  return [0, 1, 2]
    .map((a) => ({ a, v: d[a] / len }))
    .filter((c) => Math.abs(c.v) >= 0.3)
    .sort((p, q) => Math.abs(q.v) - Math.abs(p.v))
    .map((c) => names[c.a][c.v > 0 ? 0 : 1])
    .join("");
}

// The four edge labels of a view whose screen right and up are given in patient space (the
// "view" of a camera request's reply).
export function orientationLabels(view: { right: number[]; up: number[] }): { left: string; right: string; top: string; bottom: string } {
  const neg = (v: number[]) => v.map((x) => -x);
  return {
    right: orientationLetters(view.right),
    left: orientationLetters(neg(view.right)),
    top: orientationLetters(view.up),
    bottom: orientationLetters(neg(view.up)),
  };
}

// The six standard views and the reset, as orbit angles (SCENE.md: azimuth 0, elevation 0 looks
// at the patient's front, head up; positive azimuth moves the camera to the patient's left,
// positive elevation toward the head).
export const STANDARD_VIEWS: { id: string; name: string; azimuth: number; elevation: number }[] = [
  { id: "A", name: "Anterior", azimuth: 0, elevation: 0 },
  { id: "P", name: "Posterior", azimuth: 180, elevation: 0 },
  { id: "L", name: "Left", azimuth: 90, elevation: 0 },
  { id: "R", name: "Right", azimuth: -90, elevation: 0 },
  { id: "S", name: "Superior", azimuth: 0, elevation: 90 },
  { id: "I", name: "Inferior", azimuth: 0, elevation: -90 },
];
export const RESET_VIEW = { azimuth: 35, elevation: 20 };

// The orientation cube: the patient's six faces (LPS normals, as the letters name them) seen
// through a view (screen right, up and the viewing direction forward, in patient space, as a
// camera request's reply says). Returns the faces turned to the viewer, farthest first (to paint
// in order), each with its corners and centre on a screen of half-size 1 (+x right, +y up).
export interface CubeFace {
  label: string;
  facing: number; // the cosine between the face's normal and the direction to the viewer
  corners: [number, number][];
  centre: [number, number];
}
export function cubeFaces(view: { right: number[]; up: number[]; forward: number[] }): CubeFace[] {
  const faces: [string, number[]][] = [["L", [1, 0, 0]], ["R", [-1, 0, 0]], ["P", [0, 1, 0]], ["A", [0, -1, 0]], ["S", [0, 0, 1]], ["I", [0, 0, -1]]];
  const d3 = (a: number[], b: number[]) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const k = 0.55; // a unit cube's half-size on that screen (its diagonal fits)
  const project = (p: number[]): [number, number] => [k * d3(p, view.right), k * d3(p, view.up)];
  const out: CubeFace[] = [];
  for (const [label, n] of faces) {
    const facing = -d3(n, view.forward);
    if (facing <= 1e-6) continue;
    // Two axes across the face.
    const a = n[0] !== 0 ? [0, 1, 0] : [1, 0, 0];
    const b = [n[1] * a[2] - n[2] * a[1], n[2] * a[0] - n[0] * a[2], n[0] * a[1] - n[1] * a[0]];
    const corner = (s: number, t: number) => project([n[0] + s * a[0] + t * b[0], n[1] + s * a[1] + t * b[1], n[2] + s * a[2] + t * b[2]]);
    out.push({ label, facing, corners: [corner(-1, -1), corner(1, -1), corner(1, 1), corner(-1, 1)], centre: project(n) });
  }
  return out.sort((p, q) => p.facing - q.facing);
}

// The measuring tool: two clicks on the view, each picked by the server (its `point`, the first
// opaque sample in patient space, mm, at the part's rest position: an exploded view measures the
// anatomy, not the explosion). A third click starts again. `at` is where on the view (fractions).
export interface MeasurePoint {
  at: [number, number];
  point: [number, number, number];
}
export interface Measurement {
  a: MeasurePoint | null;
  b: MeasurePoint | null;
}
export function measureClick(m: Measurement, p: MeasurePoint): Measurement {
  return m.a && !m.b ? { a: m.a, b: p } : { a: p, b: null };
}
export function measuredMm(m: Measurement): number | null {
  if (!m.a || !m.b) return null;
  const [a, b] = [m.a.point, m.b.point];
  return Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
}
// 0.42 mm, 23.4 mm, 123 mm: three significant figures at most, as a ruler is read.
export function formatMm(d: number): string {
  return `${d < 10 ? d.toFixed(2) : d < 100 ? d.toFixed(1) : d.toFixed(0)} mm`;
}

// The sizes an image export offers: the view's pixels times 1 to 4, each side at most 8192 and
// the whole within the server's max_export_pixels (hello's limits); always the view's own size,
// however large (the server then refuses it with its limit, in words).
export function exportSizes(width: number, height: number, maxPixels: number): { label: string; width: number; height: number }[] {
  const out: { label: string; width: number; height: number }[] = [];
  for (const k of [1, 2, 3, 4]) {
    const w = Math.round(width * k), h = Math.round(height * k);
    if (k > 1 && (w > 8192 || h > 8192 || w * h > maxPixels)) break;
    out.push({ label: `${w}×${h}${k > 1 ? ` (${k}×)` : ""}`, width: w, height: h });
  }
  return out;
}

// The Volume and Label map menus from list_volumes: intensity images first and label maps
// (atlases) after them under their own heading in the Volume menu (an atlas can be looked at
// alone); label maps first in the Label map menu and other images after them. Each entry reads
// its name and size; a server without `kind` (older) lists everything as a volume.
export interface VolumeListing {
  name: string;
  bytes: number;
  kind?: string;
  modality?: string; // a DICOM series'
  description?: string;
  slices?: number;
  study?: { uid: string; date: string; description: string }; // a DICOM series' study
}
export interface MenuGroup {
  label: string;
  items: { value: string; text: string }[];
}
export function formatFileSize(b: number): string {
  return b >= 1 << 30 ? `${(b / (1 << 30)).toFixed(1)} GB` : b >= 1 << 20 ? `${(b / (1 << 20)).toFixed(1)} MB` : b > 0 ? `${Math.max(1, Math.round(b / 1024))} kB` : "";
}
// A DICOM date (YYYYMMDD) as YYYY-MM-DD; anything else as it is.
export function formatDicomDate(d: string): string {
  return /^\d{8}$/.test(d) ? `${d.slice(0, 4)}-${d.slice(4, 6)}-${d.slice(6)}` : d;
}
export function volumeMenus(list: VolumeListing[]): { volumes: MenuGroup[]; labels: MenuGroup[] } {
  // A DICOM series reads as its folder, modality, description and slices (the series UID of a
  // folder of several is left to the value).
  const title = (v: VolumeListing) =>
    v.modality ? [v.name.split("?series=")[0], v.modality, v.description, v.slices ? `${v.slices} slices` : ""].filter(Boolean).join(" · ") : v.name;
  const entry = (v: VolumeListing) => ({ value: v.name, text: v.bytes > 0 ? `${title(v)} — ${formatFileSize(v.bytes)}` : title(v) });
  const phantom = (v: VolumeListing) => v.name.startsWith("phantom:");
  const images = list.filter((v) => v.kind !== "labels" && !phantom(v)).map(entry);
  const atlases = list.filter((v) => v.kind === "labels").map(entry);
  const phantoms = list.filter(phantom).map(entry);
  const groups = (gs: MenuGroup[]) => gs.filter((g) => g.items.length > 0);
  // DICOM series under their study (date, then description; in the listing's order), the other
  // images under "Images".
  const studies = new Map<string, MenuGroup>();
  for (const v of list.filter((v) => v.kind !== "labels" && v.study?.uid)) {
    const s = v.study!;
    if (!studies.has(s.uid)) studies.set(s.uid, { label: `Study ${[formatDicomDate(s.date), s.description].filter(Boolean).join(" · ") || "(no date)"}`, items: [] });
    studies.get(s.uid)!.items.push(entry(v));
  }
  const plain = list.filter((v) => v.kind !== "labels" && !phantom(v) && !v.study?.uid).map(entry);
  return {
    volumes: groups([...studies.values(), { label: "Images", items: plain }, { label: "Label maps", items: atlases }, { label: "Phantoms", items: phantoms }]),
    labels: groups([{ label: "Label maps", items: atlases }, { label: "Other images", items: images }]),
  };
}
