// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Input on the view: drags turn, pan, zoom and move the window (coalesced to one message of each
// kind per animation frame), pinch and two-finger pan, the wheel, clicks that pick or measure,
// the tools (plane, measure), the standard views, and the keys.

import { Coalescer, MeasurePoint, Measurement, RESET_VIEW, STANDARD_VIEWS, clamp, dragToOrbit, dragToPan, dragToZoom, formatMm,
  measureClick, measuredMm, pinchToZoom, planeFromLine, wheelToZoom } from "./state.js";
import { Window, autoWindow, dragToWindow, windowOfTf } from "./controls.js";
import { api, change, refreshSoon, refuseOffline } from "./connection.js";
import { canvas } from "./frames.js";
import { applyCut, select, showWindow } from "./panel.js";
import { app, onScene, volumeInfo } from "./store.js";
import { $, say, toast } from "./ui.js";

const orbitAcc = new Coalescer(), panAcc = new Coalescer(), windowAcc = new Coalescer();
let zoomAcc = 1;
let framePending = false;
let windowDrag: Window | null = null; // the window a right- or ctrl-drag moves
function flushSoon(): void {
  if (framePending) return;
  framePending = true;
  requestAnimationFrame(() => {
    framePending = false;
    const h = canvas.getBoundingClientRect().height;
    const o = orbitAcc.take();
    if (o) api.fire("orbit", dragToOrbit(o.dx, o.dy, h));
    const p = panAcc.take();
    if (p) api.fire("pan", dragToPan(p.dx, p.dy, h));
    if (zoomAcc !== 1) {
      api.fire("zoom", { factor: clamp(zoomAcc, 0.001, 1000) });
      zoomAcc = 1;
    }
    const w = windowAcc.take();
    if (w && windowDrag) {
      windowDrag = dragToWindow(windowDrag, w.dx, w.dy, h, app.range);
      showWindow(windowDrag);
      api.fire("window", { width: windowDrag.width, level: windowDrag.level });
    }
    refreshSoon();
  });
}

const pointers = new Map<number, { x: number; y: number }>();
let dragMode: "orbit" | "pan" | "zoom" | "plane" | "window" | null = null;
let downAt = { x: 0, y: 0 }, moved = 0, pinch = 0;
// The view's tool, one at a time: the plane tool (P: a drag cuts) or the measuring tool (M: a
// click measures); none: a drag turns, a click picks.
let tool: "plane" | "measure" | null = null;
function setTool(t: typeof tool): void {
  if (tool === "measure" && t !== "measure") showMeasureMarks(false);
  tool = t;
  for (const name of ["plane", "measure"] as const) {
    $(`${name}-tool`).setAttribute("aria-pressed", String(tool === name));
    canvas.classList.toggle(`${name}-tool`, tool === name);
  }
}
$("measure-tool").addEventListener("click", () => setTool(tool === "measure" ? null : "measure"));
$("plane-tool").addEventListener("click", () => setTool(tool === "plane" ? null : "plane"));

canvas.addEventListener("contextmenu", (e) => e.preventDefault());
canvas.addEventListener("pointerdown", (e) => {
  if (refuseOffline()) return;
  canvas.setPointerCapture(e.pointerId);
  canvas.focus();
  pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
  if (pointers.size === 2) {
    const [a, b] = [...pointers.values()];
    pinch = Math.hypot(a.x - b.x, a.y - b.y);
    dragMode = "pan";
    return;
  }
  downAt = { x: e.clientX, y: e.clientY };
  moved = 0;
  if (tool === "plane" && e.button === 0) dragMode = "plane";
  else if (e.button === 1 || (e.button === 0 && e.shiftKey)) dragMode = "pan";
  else if (e.button === 2 || (e.button === 0 && e.ctrlKey)) {
    dragMode = "window";
    windowDrag = windowOfTf(app.scene?.transfer_function) ?? autoWindow(volumeInfo());
    app.windowDragging = true;
  } else if (e.button === 0 && e.altKey) dragMode = "zoom";
  else dragMode = "orbit";
});
canvas.addEventListener("pointermove", (e) => {
  const prev = pointers.get(e.pointerId);
  if (!prev || !dragMode) return;
  const dx = e.clientX - prev.x, dy = e.clientY - prev.y;
  pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
  moved += Math.abs(dx) + Math.abs(dy);
  if (pointers.size === 2) {
    const [a, b] = [...pointers.values()];
    const d = Math.hypot(a.x - b.x, a.y - b.y);
    zoomAcc *= pinchToZoom(pinch, d);
    pinch = d;
    panAcc.add(dx / 2, dy / 2); // each finger carries half the midpoint's motion
  } else if (dragMode === "orbit") orbitAcc.add(dx, dy);
  else if (dragMode === "pan") panAcc.add(dx, dy);
  else if (dragMode === "zoom") zoomAcc *= dragToZoom(dy);
  else if (dragMode === "window") windowAcc.add(dx, dy);
  else if (dragMode === "plane") {
    const r = canvas.getBoundingClientRect();
    const line = $("cut-line");
    line.setAttribute("x1", String(downAt.x - r.left));
    line.setAttribute("y1", String(downAt.y - r.top));
    line.setAttribute("x2", String(e.clientX - r.left));
    line.setAttribute("y2", String(e.clientY - r.top));
    return;
  }
  flushSoon();
});
function pointerEnd(e: PointerEvent): void {
  if (!pointers.has(e.pointerId)) return;
  pointers.delete(e.pointerId);
  const mode = dragMode;
  if (pointers.size > 0) return;
  dragMode = null;
  if (mode === "window") {
    windowDrag = null; // the scene, pushed after the last change, has it
    app.windowDragging = false;
  }
  const r = canvas.getBoundingClientRect();
  if (mode === "plane") {
    $("cut-line").setAttribute("x2", $("cut-line").getAttribute("x1") ?? "0");
    void cutAlongLine([downAt.x - r.left, downAt.y - r.top], [e.clientX - r.left, e.clientY - r.top], r);
  } else if (mode === "orbit" && moved < 4 && e.type === "pointerup") {
    const x = (e.clientX - r.left) / r.width, y = (e.clientY - r.top) / r.height;
    void (tool === "measure" ? measureAt(x, y) : pickAt(x, y));
  }
}
canvas.addEventListener("pointerup", pointerEnd);
canvas.addEventListener("pointercancel", pointerEnd);
canvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  zoomAcc *= wheelToZoom(e.deltaY);
  flushSoon();
}, { passive: false });
canvas.addEventListener("dblclick", () => void resetCamera());

async function cutAlongLine(a: [number, number], b: [number, number], r: DOMRect): Promise<void> {
  const s = await api.request("get_scene");
  const plane = planeFromLine(s.scene.camera, r.width, r.height, a, b);
  if (!plane) return;
  const cut = s.scene.cut ?? {}; // the live cut, if any: the new plane cuts its parts again
  cut.planes = [...(cut.planes ?? []), { point: [plane.point.x, plane.point.y, plane.point.z], normal: [plane.normal.x, plane.normal.y, plane.normal.z] }].slice(-12);
  await applyCut(cut);
}

// The camera to one of the standard views or the reset (framing the parts).
function orbitTo(v: { azimuth: number; elevation: number }): Promise<any> {
  return change("camera", { camera: { orbit: { azimuth: v.azimuth, elevation: v.elevation } } });
}
async function resetCamera(): Promise<void> {
  await orbitTo(RESET_VIEW);
}
for (const b of document.querySelectorAll<HTMLButtonElement>("#views [data-view]")) {
  const v = STANDARD_VIEWS.find((w) => w.id === b.dataset.view);
  if (v) b.addEventListener("click", () => void orbitTo(v));
}
$("view-reset").addEventListener("click", () => void resetCamera());

// ---- pick and measure ---------------------------------------------------------------------

// The measuring tool (M): each click is picked; two give the distance between the points the
// rays met (patient space, the parts at rest). The marks stand where the clicks were and go
// when the camera moves (they would point elsewhere); the distance stays in the panel.
let measurement: Measurement = { a: null, b: null }, measureCamera = "";
async function measureAt(x: number, y: number): Promise<void> {
  try {
    const r = await pick(x, y);
    if (!Array.isArray(r.point) || !(r.opacity > 0)) {
      toast("Nothing there to measure: click on the volume or a part.");
      return;
    }
    measurement = measureClick(measurement, { at: [x, y], point: r.point });
    measureCamera = JSON.stringify(app.scene?.camera ?? null);
    const d = measuredMm(measurement);
    $("measure-out").textContent = d === null ? "click the second point" : formatMm(d);
    showMeasureMarks(true);
  } catch (e) {
    say(e, "pick");
  }
}
function showMeasureMarks(on: boolean): void {
  const marks = $("measure-marks");
  marks.setAttribute("visibility", on && measurement.a ? "visible" : "hidden");
  if (!on || !measurement.a) return;
  const v = canvas.getBoundingClientRect(), pane = $("view-wrap").getBoundingClientRect();
  const px = (p: MeasurePoint) => [p.at[0] * v.width + v.left - pane.left, p.at[1] * v.height + v.top - pane.top];
  const [ax, ay] = px(measurement.a), [bx, by] = measurement.b ? px(measurement.b) : [ax, ay];
  for (const [id, x, y] of [["measure-a", ax, ay], ["measure-b", bx, by]] as const) {
    $(id).setAttribute("cx", String(x));
    $(id).setAttribute("cy", String(y));
  }
  $("measure-b").setAttribute("visibility", measurement.b ? "visible" : "hidden");
  const line = $("measure-line");
  line.setAttribute("x1", String(ax)), line.setAttribute("y1", String(ay));
  line.setAttribute("x2", String(bx)), line.setAttribute("y2", String(by));
}
onScene((scene) => {
  if (measurement.a && JSON.stringify(scene?.camera ?? null) !== measureCamera) showMeasureMarks(false);
});

// The server's pick at a point of the view (fractions from its top left).
function pick(x: number, y: number): Promise<any> {
  return api.request("pick", { x: clamp(x, 0, 1), y: clamp(y, 0, 1) });
}
async function pickAt(x: number, y: number): Promise<void> {
  try {
    const r = await pick(x, y);
    showPickTip(x, y, r);
    if (r.part >= 0) await select(r.part);
  } catch (e) {
    say(e, "pick");
  }
}

// The name of what a click met, beside the pointer for a few seconds.
let tipTimer = 0;
function showPickTip(x: number, y: number, r: any): void {
  const tip = $("pick-tip");
  const name = r.part >= 0 ? String(r.name ?? `part ${r.part}`) : "";
  const labels = Array.isArray(r.labels) && r.labels.length ? ` (label ${r.labels.slice(0, 4).join(", ")}${r.labels.length > 4 ? ", …" : ""})` : "";
  if (!name) {
    tip.hidden = true;
    return;
  }
  tip.textContent = name + labels;
  const pane = $("view-wrap").getBoundingClientRect(), v = canvas.getBoundingClientRect();
  tip.style.left = `${Math.min(v.width - 40, x * v.width + 12) + v.left - pane.left}px`;
  tip.style.top = `${y * v.height + 12 + v.top - pane.top}px`;
  tip.hidden = false;
  window.clearTimeout(tipTimer);
  tipTimer = window.setTimeout(() => (tip.hidden = true), 3000);
}

// ---- keys ---------------------------------------------------------------------------------

const help = $<HTMLDialogElement>("help");
$("help-button").addEventListener("click", () => help.showModal());

window.addEventListener("keydown", (e) => {
  // While the help is open (a modal: the view behind it takes no input) only "?" acts, closing
  // it; Escape is the dialog's own (it closes it), never a tool's.
  if (help.open) {
    if (e.key === "?") {
      help.close();
      e.preventDefault();
    }
    return;
  }
  const t = e.target as HTMLElement;
  if (t && (t.tagName === "INPUT" || t.tagName === "SELECT" || t.tagName === "TEXTAREA") && t !== canvas) return;
  const step = 5;
  const k = e.key;
  if (k !== "?" && k !== "Escape" && k !== "Tab" && refuseOffline()) return;
  if (k === "?") help.showModal();
  else if (k.startsWith("Arrow")) {
    const dx = k === "ArrowLeft" ? -1 : k === "ArrowRight" ? 1 : 0, dy = k === "ArrowUp" ? -1 : k === "ArrowDown" ? 1 : 0;
    if (e.shiftKey) api.fire("pan", { dx: dx * 0.05, dy: -dy * 0.05 });
    else api.fire("orbit", { azimuth: -dx * step, elevation: dy * step });
    refreshSoon();
  } else if (k === "+" || k === "=") api.fire("zoom", { factor: 1.1 });
  else if (k === "-" || k === "_") api.fire("zoom", { factor: 1 / 1.1 });
  else if (k === "r" || k === "R" || k === "0") void resetCamera();
  else if (/^[1-6]$/.test(k)) void orbitTo(STANDARD_VIEWS[+k - 1]);
  else if (k === "e" || k === "E") {
    const el = $<HTMLInputElement>("progress");
    el.value = String(clamp(+el.value + (e.shiftKey ? -0.1 : 0.1), 0, 1));
    el.dispatchEvent(new Event("input"));
  } else if (k === "p" || k === "P") setTool(tool === "plane" ? null : "plane");
  else if (k === "m" || k === "M") setTool(tool === "measure" ? null : "measure");
  else if (k === "Escape" && tool) setTool(null);
  else if (k === "s" || k === "S") api.fire("render_still");
  else return;
  e.preventDefault();
});
