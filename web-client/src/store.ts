// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The one source of truth of the page: the session's scene document as the server last told it
// (a `scene` event, or get_scene from a server without them), the volume it shows (the
// open_volume or set_scene ack) and the page's own settings. Controls render from it
// (onScene / onVolume listeners) and change it only by asking the server (connection.ts's
// change()); the server's answer comes back here.

import { FrameHeader } from "./protocol.js";
import { LabelEntry, OpacityPoints, partsOfScene } from "./state.js";
import { VolumeInfo } from "./controls.js";

export const app = {
  connected: false,
  framesDrawn: 0,
  lastFrame: 0,
  lastHeader: null as FrameHeader | null,
  scene: null as any, // the last scene document (kept for restore)
  parts: [] as LabelEntry[],
  selected: -1, // the part the panel selects (the scene's layout.select, or the user's pick before it lands)
  histogram: null as null | { bins: number[]; lo: number; hi: number },
  range: [0, 1] as [number, number],
  units: "",
  revision: 0, // the last scene event's (a new session starts again)
  restoring: false, // a reconnect's set_scene is under way: scene events wait
  cubeFront: "", // the orientation cube's face most turned to the viewer
  opacity: [] as OpacityPoints,
  extent: [200, 200, 200] as number[],
  center: [0, 0, 0] as number[],
  reconnects: 0,
  instance: "", // the server serving the session (hello's instance)
  maxExportPixels: 4096 * 4096, // hello's limits.max_export_pixels
  windowDragging: false, // a right- or ctrl-drag moves the window: the fields follow the drag, not the scene
  errors: [] as string[],
};
(window as any).__cutaway = app; // for tests and the curious

const sceneListeners: ((scene: any) => void)[] = [];
const volumeListeners: (() => void)[] = [];
export function onScene(f: (scene: any) => void): void {
  sceneListeners.push(f);
}
export function onVolume(f: () => void): void {
  volumeListeners.push(f);
}

// The scene as the server has it: kept (this tab's storage too, for ?restore=1), and every
// control shown from it.
export function keepScene(scene: any): void {
  app.scene = scene;
  try {
    sessionStorage.setItem("cutaway.scene", JSON.stringify(scene)); // this tab's, not the browser's
  } catch {
    /* storage may be off */
  }
  app.parts = partsOfScene(scene);
  const sel = scene?.layout?.select?.part;
  app.selected = typeof sel === "number" ? sel : -1;
  const tf = scene?.transfer_function;
  if (tf && Array.isArray(tf.opacity)) app.opacity = windowed(tf.opacity, tf.window);
  for (const f of sceneListeners) f(scene);
}

// What an open_volume or set_scene ack (or the start scene's) tells of the volume.
export function takeVolumeInfo(result: any): void {
  if (Array.isArray(result?.extent)) app.extent = result.extent;
  if (Array.isArray(result?.center)) app.center = result.center;
  if (result?.histogram) app.histogram = result.histogram;
  if (Array.isArray(result?.range)) app.range = [result.range[0], result.range[1]];
  if (typeof result?.units === "string") app.units = result.units;
  for (const f of volumeListeners) f();
}

export function volumeInfo(): VolumeInfo {
  return { units: app.units, range: app.range, histogram: app.histogram };
}

// Opacity points in data values: the window (when set) maps the points' span onto its own.
function windowed(points: number[][], w: { width: number; level: number } | null | undefined): OpacityPoints {
  const pts = points.map((p) => [p[0], p[1]] as [number, number]);
  if (!w || pts.length < 2) return pts;
  const lo = pts[0][0], hi = pts[pts.length - 1][0];
  const span = Math.max(1e-12, hi - lo);
  return pts.map(([v, a]) => [w.level - w.width / 2 + ((v - lo) / span) * w.width, a] as [number, number]);
}

// This tab's scene from before a reload, put back on first connect only when asked (?restore=1);
// reconnects always restore the session's scene.
export function takeStoredScene(): void {
  if (new URLSearchParams(location.search).get("restore") !== "1") return;
  try {
    const s = sessionStorage.getItem("cutaway.scene");
    if (s) app.scene = JSON.parse(s);
  } catch {
    /* ignore */
  }
}
