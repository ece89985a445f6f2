// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The view: frames decoded off the main thread (createImageBitmap), drawn when decoded unless a
// newer one already was, acknowledged once drawn (nothing queues behind a decode); the canvas
// following its box and the device pixel ratio (the server renders at that size); the status
// line; the orientation letters and cube following the camera.

import { FrameHeader, frameJpeg, parseFrameHeader } from "./protocol.js";
import { FrameStats, clamp, cubeFaces, formatBytesPerSecond, orientationLabels } from "./state.js";
import { api, isOpen } from "./connection.js";
import { app } from "./store.js";
import { $, toast } from "./ui.js";

export const canvas = $<HTMLCanvasElement>("view");
const ctx = canvas.getContext("2d")!;
const stats = new FrameStats();

// An exported frame (PROTOCOL.md `render_still` with a size or format) goes here, never to the view.
let exported: (h: FrameHeader, bytes: Uint8Array) => void = () => {};
export function onExported(f: typeof exported): void {
  exported = f;
}
const resizeListeners: (() => void)[] = [];
export function onResize(f: () => void): void {
  resizeListeners.push(f);
}

export async function onFrame(buf: ArrayBuffer): Promise<void> {
  let h: FrameHeader;
  try {
    h = parseFrameHeader(buf);
  } catch (e) {
    toast((e as Error).message);
    return;
  }
  if (h.exported) {
    exported(h, frameJpeg(buf));
    api.fire("ack_frame", { frame: h.frame });
    return;
  }
  const now = performance.now();
  stats.add(now, buf.byteLength);
  const sent = api.sentAt.get(h.lastCommand);
  // A still's refinements come later by design: the latency is the still's, not theirs.
  if (sent !== undefined && !h.refined) stats.latencyMs = now - sent;
  let bmp: ImageBitmap;
  try {
    bmp = await createImageBitmap(new Blob([frameJpeg(buf) as BlobPart], { type: "image/jpeg" }));
  } catch (e) {
    toast(`frame ${h.frame}: ${(e as Error).message}`);
    api.fire("ack_frame", { frame: h.frame });
    return;
  }
  if (h.frame > app.lastFrame) {
    app.lastFrame = h.frame;
    app.lastHeader = h;
    drawFitted(bmp);
    // A frame while moving is a draft: the still replaces it when the input stops.
    $("refining").hidden = h.still;
    app.framesDrawn++;
  }
  bmp.close();
  api.fire("ack_frame", { frame: h.frame });
}

// A frame of another aspect than the canvas (the first, rendered before the server had our
// size) is drawn whole and centred, not stretched.
function drawFitted(bmp: ImageBitmap): void {
  const k = Math.min(canvas.width / bmp.width, canvas.height / bmp.height);
  const w = bmp.width * k, h = bmp.height * k;
  if (Math.abs(w - canvas.width) > 1 || Math.abs(h - canvas.height) > 1) {
    ctx.fillStyle = "#000";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
  }
  ctx.drawImage(bmp, (canvas.width - w) / 2, (canvas.height - h) / 2, w, h);
}

function updateStatus(): void {
  const now = performance.now();
  $("st-fps").textContent = `${stats.fps(now)} fps`;
  $("st-latency").textContent = stats.latencyMs === null ? "– ms" : `${stats.latencyMs.toFixed(0)} ms`;
  $("st-bw").textContent = formatBytesPerSecond(stats.bytesPerSecond(now));
  const h = app.lastHeader;
  const kind = h && h.still && h.pass > 1 ? `still, ${h.pass} passes` : h?.still ? "still" : h?.preview ? "preview" : "interactive";
  $("st-quality").textContent = h ? `${kind} ${h.width}×${h.height} @${h.resolutionPercent}% q${h.jpegQuality}` : "–";
}
window.setInterval(updateStatus, 250);

let sizeTimer = 0;
export function sendSize(): void {
  const r = canvas.getBoundingClientRect();
  const dpr = clamp(window.devicePixelRatio || 1, 0.25, 4);
  const w = Math.max(1, Math.round(r.width)), h = Math.max(1, Math.round(r.height));
  // Resizing clears the canvas: only when the size really changes.
  if (canvas.width !== Math.round(w * dpr)) canvas.width = Math.round(w * dpr);
  if (canvas.height !== Math.round(h * dpr)) canvas.height = Math.round(h * dpr);
  for (const f of resizeListeners) f();
  if (isOpen()) api.fire("size", { width: Math.min(w, 8192), height: Math.min(h, 8192), device_pixel_ratio: dpr });
}
new ResizeObserver(() => {
  window.clearTimeout(sizeTimer);
  sizeTimer = window.setTimeout(sendSize, 60);
}).observe(canvas);

// Patient-orientation letters on the view's edges, following the camera.
export function showOrientation(view: { right: number[]; up: number[]; forward: number[] }): void {
  const l = orientationLabels(view);
  for (const edge of ["left", "right", "top", "bottom"] as const) $(`orient-${edge}`).textContent = l[edge];
  drawCube(view);
}

// The orientation cube in the view's corner: the patient's faces turned as the camera sees them.
function drawCube(view: { right: number[]; up: number[]; forward: number[] }): void {
  if (!Array.isArray(view.forward)) return;
  const c = $<HTMLCanvasElement>("orient-cube");
  const g = c.getContext("2d")!;
  const s = c.width / 2;
  g.clearRect(0, 0, c.width, c.height);
  const faces = cubeFaces(view);
  for (const f of faces) {
    g.beginPath();
    f.corners.forEach(([x, y], i) => (i ? g.lineTo(s + x * s, s - y * s) : g.moveTo(s + x * s, s - y * s)));
    g.closePath();
    g.fillStyle = `rgba(40, 60, 85, ${0.55 + 0.4 * f.facing})`;
    g.fill();
    g.strokeStyle = "#9fb3c8";
    g.stroke();
    if (f.facing > 0.2) {
      g.fillStyle = "#ffd35f";
      g.font = `bold ${Math.round(9 + 8 * f.facing)}px system-ui, sans-serif`;
      g.textAlign = "center";
      g.textBaseline = "middle";
      g.fillText(f.label, s + f.centre[0] * s, s - f.centre[1] * s);
    }
  }
  app.cubeFront = faces.length ? faces[faces.length - 1].label : "";
}
