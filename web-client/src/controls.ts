// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// What every control shows, read from the scene the server renders (a get_scene document) and the
// volume it shows (the open_volume or set_scene ack): the panel never shows a value the image does
// not have. And window/level as radiologists use it: the window the transfer function renders
// with, CT windows for CT only, an automatic window from the histogram, and the drag that moves
// both. Pure functions: the page applies them (main.ts), the unit tests check them.

import { clamp } from "./state.js";

export const TF_PRESETS = ["CT-AAA", "CT-Bone", "CT-Cardiac", "CT-Lung", "CT-Muscle", "CT-Soft-Tissue", "MR-Angio", "MR-Default",
  "MR-T2-Brain", "MIP", "MinIP"];

export interface Window {
  width: number;
  level: number;
}

// CT windows in Hounsfield units (width, level), the usual radiology settings.
export const CT_WINDOWS: { name: string; width: number; level: number }[] = [
  { name: "Brain", width: 80, level: 40 },
  { name: "Soft tissue", width: 400, level: 40 },
  { name: "Abdomen", width: 400, level: 50 },
  { name: "Lung", width: 1500, level: -600 },
  { name: "Bone", width: 1800, level: 400 },
];

export interface VolumeInfo {
  units: string; // "HU" for CT
  range: [number, number];
  histogram: { bins: number[]; lo: number; hi: number } | null;
}

export function isCt(v: VolumeInfo | null): boolean {
  return v?.units === "HU";
}

// The window a transfer function renders with: its own window where set, else the span of its
// opacity points (what a window of that width and level leaves unchanged).
export function windowOfTf(tf: any): Window | null {
  if (tf?.window && tf.window.width > 0) return { width: +tf.window.width, level: +tf.window.level };
  const pts: number[][] = Array.isArray(tf?.opacity) ? tf.opacity : [];
  if (pts.length < 2) return null;
  const lo = +pts[0][0], hi = +pts[pts.length - 1][0];
  if (!(hi > lo)) return null;
  return { width: hi - lo, level: (lo + hi) / 2 };
}

// A window over the bulk of the voxels: from the 1st to the 99th percentile of the histogram.
// For an MR volume the lowest bin (the air around the head, most of the voxels) is left out.
export function autoWindow(v: VolumeInfo): Window {
  const [lo, hi] = v.range;
  const h = v.histogram;
  if (!h || !h.bins.length || !(h.hi > h.lo)) return { width: Math.max(1e-3, hi - lo), level: (lo + hi) / 2 };
  const skip = isCt(v) ? 0 : 1;
  const bins = h.bins.map((b, i) => (i < skip ? 0 : Math.max(0, b)));
  const total = bins.reduce((a, b) => a + b, 0);
  const w = (h.hi - h.lo) / bins.length;
  if (!(total > 0)) return { width: Math.max(1e-3, hi - lo), level: (lo + hi) / 2 };
  const at = (q: number, upper: boolean) => {
    let acc = 0;
    for (let i = 0; i < bins.length; i++) {
      acc += bins[i];
      if (acc >= q * total) return h.lo + (i + (upper ? 1 : 0)) * w;
    }
    return h.hi;
  };
  const a = at(0.01, false), b = at(0.99, true);
  return { width: Math.max(w, b - a), level: (a + b) / 2 };
}

// The window/level drag (right- or ctrl-drag): right widens, left narrows (by a factor, so it
// works alike for 80 HU and 4000); down raises the level, up lowers it (by the window's width per
// view height). Width at least a thousandth of the volume's range.
export function dragToWindow(w: Window, dx: number, dy: number, viewHeight: number, range: [number, number]): Window {
  const span = Math.max(1e-9, range[1] - range[0]);
  const width = clamp(w.width * Math.exp(dx * 0.005), span * 1e-3, span * 10);
  const level = clamp(w.level + (dy / Math.max(1, viewHeight)) * w.width, range[0] - span, range[1] + span);
  return { width, level };
}

// Rounds a window for the fields: as many digits as the volume's range needs.
export function roundWindow(w: Window, range: [number, number]): Window {
  const span = Math.abs(range[1] - range[0]) || 1;
  const digits = clamp(3 - Math.floor(Math.log10(span)), 0, 6);
  const k = 10 ** digits;
  return { width: Math.round(w.width * k) / k, level: Math.round(w.level * k) / k };
}

// The values of the panel's controls for a scene: preset (the transfer function's name, or
// "custom" for an edited one), window and level, the layout's progress and coefficients, the still
// quality, the context opacity.
export interface Controls {
  preset: string;
  window: Window | null;
  progress: number;
  distance: number;
  view: number;
  spacing: number;
  ret: number;
  still: string;
  context: number;
}

export function controlsOfScene(scene: any): Controls {
  const tf = scene?.transfer_function;
  const name = String(tf?.name ?? "");
  const l = scene?.layout ?? {};
  const num = (v: any, d: number) => (typeof v === "number" && Number.isFinite(v) ? v : d);
  return {
    preset: TF_PRESETS.includes(name) ? name : "custom",
    window: windowOfTf(tf),
    progress: num(l.progress, 0),
    distance: num(l.distance, 0.5),
    view: num(l.view, 0),
    spacing: num(l.spacing, 1),
    ret: num(l.return, 1),
    still: String(scene?.quality?.preset ?? "standard"),
    context: num(scene?.context?.opacity, 0),
  };
}

// An error as the panel says it: plain words for the user, the server's own text (field and
// message) as the detail shown on hover. Codes as PROTOCOL.md's error-code table.
export function plainError(code: string | undefined, field: string | undefined, message: string | undefined): { text: string; detail: string } {
  const m = String(message ?? "");
  const detail = field ? `${field}: ${m}` : m;
  let text: string;
  if (code === "invalid") {
    if (/no cut/.test(m)) text = "Cut the volume first (Cut slabs, Cut box or One part per label).";
    else if (/no volume open/.test(m)) text = "Open a volume first.";
    else if (/cost|samples|limit|at most/.test(m)) text = "That is more than this server renders: choose a smaller size, a lower quality or fewer parts.";
    else if (/no label map/.test(m)) text = "This volume has no label map: choose one under Label map and open the volume again.";
    else if (/no part|no label/.test(m)) text = "That part or label is not in the current cut.";
    else text = "The server refused that setting.";
  } else if (code === "volume") text = "The volume could not be opened (unreadable, or too large for the server's memory).";
  else if (code === "pacs") text = "The PACS could not be reached or refused the request.";
  else if (code === "rate_limited") text = "Too many changes at once: some were dropped.";
  else if (code === "unavailable") text = "The server is full or restarting; the client will try again.";
  else if (code === "render" || code === "encode") text = "A frame could not be drawn; the last good view stays.";
  else if (code === "internal") text = "The server hit a defect (its log has the details).";
  else text = m || "Something went wrong.";
  return { text, detail };
}
