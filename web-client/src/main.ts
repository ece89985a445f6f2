// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The browser client: one WebSocket to cutaway-server, frames drawn as they arrive, the controls.

import { FrameHeader, Json, Requests, ServerError, frameJpeg, parseFrameHeader, PROTOCOL_VERSION } from "./protocol.js";
import {
  Coalescer, FrameStats, LabelEntry, OpacityPoints, backoffMs, clamp, dragToOrbit, dragToPan, dragToZoom,
  filterParts, formatBytesPerSecond, orientationLabels, partsOfScene, pinchToZoom, planeFromLine,
  RESET_VIEW, STANDARD_VIEWS, cubeFaces, exportSizes, volumeMenus, VolumeListing, Measurement, MeasurePoint, measureClick, measuredMm, formatMm,
  wheelToZoom, SESSION_PARAM, newSessionKey, moveDelayMs,
} from "./state.js";
import { OpacityEditor } from "./tf-editor.js";
import { CT_WINDOWS, TF_PRESETS, VolumeInfo, Window, autoWindow, controlsOfScene, dragToWindow, isCt, plainError, roundWindow, windowOfTf } from "./controls.js";

const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;
const canvas = $<HTMLCanvasElement>("view");
const ctx = canvas.getContext("2d")!;

// What the page knows of the session; `scene` is the last get_scene document (kept for restore).
const app = {
  connected: false,
  framesDrawn: 0,
  lastFrame: 0,
  lastHeader: null as FrameHeader | null,
  scene: null as any,
  parts: [] as LabelEntry[],
  selected: -1,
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
  errors: [] as string[],
};
(window as any).__cutaway = app; // for tests and the curious

let ws: WebSocket | null = null;
let api = new Requests(() => {});
const stats = new FrameStats();
let attempt = 0;
let moving = false; // closing on purpose to move the session to another server

// The session key: random, kept for this tab (a reload keeps it), sent on every connect so a
// gateway brings the tab back to the same server (PROTOCOL.md, "Several servers").
const sessionKey: string = (() => {
  try {
    const k = sessionStorage.getItem("cutaway.session");
    if (k) return k;
  } catch {
    /* storage may be off */
  }
  const k = newSessionKey(crypto.getRandomValues(new Uint8Array(16)));
  try {
    sessionStorage.setItem("cutaway.session", k);
  } catch {
    /* then one key per page load */
  }
  return k;
})();
(window as any).__cutawaySession = sessionKey;
// A request on the page's session, for tests and the console: what the server answers, unchanged.
(window as any).__cutawayRequest = (type: string, fields: Record<string, Json> = {}) => api.request(type, fields);

function wsUrl(): string {
  const token = new URLSearchParams(location.search).get("token");
  const proto = location.protocol === "https:" ? "wss" : "ws";
  return `${proto}://${location.host}/ws?${SESSION_PARAM}=${sessionKey}${token ? `&token=${encodeURIComponent(token)}` : ""}`;
}

function setConn(text: string): void {
  $("st-conn").textContent = text;
}

// A message at the view's foot: plain words, the server's own text on hover.
let toastTimer = 0;
function toast(text: string, detail = ""): void {
  const t = $("toast");
  t.textContent = text;
  t.title = detail;
  t.hidden = false;
  app.errors.push(detail ? `${text} (${detail})` : text);
  window.clearTimeout(toastTimer);
  toastTimer = window.setTimeout(() => (t.hidden = true), 5000);
}
// An error of a request, said plainly (a server's error by its code; a dropped connection as such).
function say(e: unknown, what = ""): void {
  if (e instanceof ServerError) {
    const p = plainError(e.reply.code, e.reply.field, e.reply.message);
    toast(p.text, what ? `${what}: ${p.detail}` : p.detail);
  } else toast(`${what ? what + ": " : ""}${(e as Error).message}`);
}

// Offline: a banner, the view dimmed, every control disabled; gestures and keys are refused with
// a word rather than dropped silently.
function setOffline(text: string | null): void {
  document.body.classList.toggle("offline", text !== null);
  const b = $("offline");
  b.hidden = text === null;
  b.textContent = text ?? "";
  for (const f of document.querySelectorAll<HTMLFieldSetElement>("#controls fieldset")) f.disabled = text !== null;
}
function refuseOffline(): boolean {
  if (app.connected) return false;
  toast("Not connected: nothing is sent until the connection is back.");
  return true;
}

function connect(): void {
  setConn(attempt ? `reconnecting (try ${attempt})` : "connecting");
  const sock = new WebSocket(wsUrl());
  sock.binaryType = "arraybuffer";
  app.lastFrame = 0; // frame numbers start again with each session
  app.revision = 0; // and scene revisions
  ws = sock;
  api = new Requests((text) => sock.readyState === WebSocket.OPEN && sock.send(text));
  sock.onopen = () => void onOpen();
  sock.onmessage = (ev) => {
    if (typeof ev.data === "string") onText(ev.data);
    else void onFrame(ev.data as ArrayBuffer);
  };
  sock.onclose = () => {
    if (ws !== sock) return;
    app.connected = false;
    api.failAll("connection closed");
    // A move (the server drains) reconnects at once; a lost connection backs off.
    const delay = moving ? 0 : backoffMs(attempt++, Math.random());
    if (moving) attempt = Math.max(attempt, 1); // counted as a reconnect
    setOffline(moving ? "Moving the session to another server…" : `Connection lost: reconnecting (try ${attempt}). The view is paused; changes are not sent until it is back.`);
    moving = false;
    setConn(`disconnected; retry in ${(delay / 1000).toFixed(1)} s`);
    window.setTimeout(connect, delay);
  };
}

async function onOpen(): Promise<void> {
  // A reconnect puts the scene back as it was: the one kept now (the new session's start scene,
  // told in a scene event before the restore, must not replace it; `restoring` holds events off).
  const keep = app.scene;
  const restoring = keep !== null;
  app.restoring = restoring;
  try {
    const hello = await api.request("hello", { version: PROTOCOL_VERSION, client: "cutaway-web 0.1", scene_events: true });
    sceneEvents = (hello.capabilities ?? []).includes("scene_events");
    app.connected = true;
    app.instance = hello.instance ?? "";
    maxExportPixels = +(hello.limits?.max_export_pixels ?? 0) || 4096 * 4096;
    if (attempt > 0) app.reconnects++;
    attempt = 0;
    setConn("connected");
    setOffline(null);
    $("pacs").hidden = !(hello.capabilities ?? []).includes("pacs");
    sendSize();
    await listVolumes();
    if (restoring) {
      takeVolumeInfo(await api.request("set_scene", { scene: keep }));
      sendSize();
    }
    app.restoring = false;
    // The still quality comes with the scene (the server's start scene, or the one restored); the
    // quality while moving is the session's own: the panel's, on every connect (a new session's
    // default holds no frame rate).
    await change("quality", { interactive: interactiveQuality() });
    await refreshScene();
  } catch (e) {
    app.restoring = false;
    say(e, "connect");
  }
}

// The server drains: soon (once the gateway can see it is not ready), take the scene, close, and
// reconnect; the reconnect restores the scene on whichever server the gateway picks.
async function moveSession(seconds: number): Promise<void> {
  const sock = ws;
  setConn("server draining; moving");
  await new Promise((r) => window.setTimeout(r, moveDelayMs(seconds, Math.random())));
  if (ws !== sock || !sock || sock.readyState !== WebSocket.OPEN) return;
  await refreshScene();
  moving = true;
  sock.close(1000, "moving");
}

// The open_volume or set_scene whose read the progress bar shows.
let loadingId: number | undefined;
function hideLoad(): void {
  loadingId = undefined;
  $<HTMLProgressElement>("load-progress").hidden = true;
  $("load-text").textContent = "";
}

function onText(text: string): void {
  const r = api.handle(text);
  // A failed open ends with its error alone (no `loaded`).
  if (r.type === "error" && loadingId !== undefined && r.id === loadingId) hideLoad();
  if (r.type === "ack" && r.result?.view) showOrientation(r.result.view);
  if (r.type === "event") {
    const p = $<HTMLProgressElement>("load-progress");
    if (r.event === "loading") {
      loadingId = r.body?.id;
      p.hidden = false;
      p.removeAttribute("value"); // indeterminate until a fraction comes
      $("load-text").textContent = `loading ${r.body?.name ?? ""}`;
    } else if (r.event === "progress" && typeof r.body?.fraction === "number") {
      p.value = r.body.fraction;
    } else if (r.event === "loaded") {
      hideLoad();
    } else if (r.event === "draining") {
      void moveSession(Number(r.body?.seconds ?? 0));
    } else if (r.event === "scene" && r.body?.scene && !app.restoring) {
      // Revisions only grow within a session; a reconnect starts a new one.
      if (!(Number(r.body.revision) < app.revision)) {
        app.revision = Number(r.body.revision);
        keepScene(r.body.scene);
      }
    }
  } else if (r.type === "error" && (r.id === null || r.id === undefined || r.id === -1)) {
    const p = plainError(r.code, r.field, r.message); // unsolicited (a frame failed): said once per cause
    toast(p.text, p.detail);
  } else if (r.type === "ack" && r.id === 0 && r.result?.histogram) {
    // The server's start scene (request 0, sent for us).
    takeVolumeInfo(r.result);
  }
}

// Frames: decoded off the main thread (createImageBitmap), drawn when decoded unless a newer one
// already was, acknowledged once drawn. Nothing queues behind a decode.
async function onFrame(buf: ArrayBuffer): Promise<void> {
  let h: FrameHeader;
  try {
    h = parseFrameHeader(buf);
  } catch (e) {
    toast((e as Error).message);
    return;
  }
  if (h.exported) {
    saveExport(h, frameJpeg(buf));
    api.fire("frame_ack", { frame: h.frame });
    return;
  }
  const now = performance.now();
  stats.add(now, buf.byteLength);
  const sent = api.sentAt.get(h.lastCommand);
  if (sent !== undefined) stats.latencyMs = now - sent;
  let bmp: ImageBitmap;
  try {
    bmp = await createImageBitmap(new Blob([frameJpeg(buf) as BlobPart], { type: "image/jpeg" }));
  } catch (e) {
    toast(`frame ${h.frame}: ${(e as Error).message}`);
    api.fire("frame_ack", { frame: h.frame });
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
  api.fire("frame_ack", { frame: h.frame });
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
  $("st-quality").textContent = h ? `${h.still ? "still" : "interactive"} ${h.width}×${h.height} @${h.resolutionPercent}% q${h.jpegQuality}` : "–";
}
window.setInterval(updateStatus, 250);

// The canvas follows its box and the device pixel ratio; the server renders at that size.
let sizeTimer = 0;
function sendSize(): void {
  const r = canvas.getBoundingClientRect();
  const dpr = clamp(window.devicePixelRatio || 1, 0.25, 4);
  const w = Math.max(1, Math.round(r.width)), h = Math.max(1, Math.round(r.height));
  // Resizing clears the canvas: only when the size really changes.
  if (canvas.width !== Math.round(w * dpr)) canvas.width = Math.round(w * dpr);
  if (canvas.height !== Math.round(h * dpr)) canvas.height = Math.round(h * dpr);
  fillExportSizes();
  if (app.connected || ws?.readyState === WebSocket.OPEN) api.fire("size", { width: Math.min(w, 8192), height: Math.min(h, 8192), device_pixel_ratio: dpr });
}
new ResizeObserver(() => {
  window.clearTimeout(sizeTimer);
  sizeTimer = window.setTimeout(sendSize, 60);
}).observe(canvas);

// ---- the scene as the server has it -------------------------------------------------------

// The server pushes the scene after each change (`scene` events, asked for in hello); a server
// without them is asked for it 400 ms after a change.
let sceneEvents = false;
let refreshTimer = 0;
function refreshSoon(): void {
  if (sceneEvents) return;
  window.clearTimeout(refreshTimer);
  refreshTimer = window.setTimeout(() => void refreshScene(), 400);
}

async function refreshScene(): Promise<void> {
  try {
    const r = await api.request("get_scene");
    keepScene(r.scene);
  } catch (e) {
    // Before any volume is open (a server without a start scene) there is no scene to keep.
    if (e instanceof ServerError && !e.message.includes("no volume open")) say(e);
  }
}

// Every control shows the scene as the server has it (controls.ts): after connect, reconnect,
// restore and every change.
function keepScene(scene: any): void {
  app.scene = scene;
  try {
    sessionStorage.setItem("cutaway.scene", JSON.stringify(scene)); // this tab's, not the browser's
  } catch {
    /* storage may be off */
  }
  takeScene(scene);
}

function takeScene(scene: any): void {
  app.parts = partsOfScene(scene);
  if (measurement.a && JSON.stringify(scene?.camera ?? null) !== measureCamera) showMeasureMarks(false);
  const sel = scene?.layout?.select?.part;
  showSelected(typeof sel === "number" ? sel : -1);
  const c = controlsOfScene(scene);
  showSelect("preset", c.preset);
  showSelect("still-quality", c.still);
  const setRange = (id: string, v: number) => {
    if (document.activeElement !== $(id)) $<HTMLInputElement>(id).value = String(v);
  };
  setRange("explode", c.factor);
  $("explode-out").textContent = c.factor.toFixed(2);
  setRange("k-explode", c.explode);
  setRange("k-view", c.view);
  setRange("k-spacing", c.spacing);
  setRange("k-return", c.ret);
  setRange("context", c.context);
  if (!windowDrag) showWindow(c.window);
  renderPartList();
  const tf = scene?.transfer_function;
  if (tf && Array.isArray(tf.opacity)) app.opacity = windowed(tf.opacity, tf.window);
  if (scene?.volume) {
    const vsel = $<HTMLSelectElement>("volume");
    if ([...vsel.options].some((o) => o.value === scene.volume)) vsel.value = scene.volume;
  }
  tfEditor.draw();
}

// Opacity points in data values: the window (when set) maps the points' span onto its own.
function windowed(points: number[][], w: { width: number; level: number } | null | undefined): OpacityPoints {
  const pts = points.map((p) => [p[0], p[1]] as [number, number]);
  if (!w || pts.length < 2) return pts;
  const lo = pts[0][0], hi = pts[pts.length - 1][0];
  const span = Math.max(1e-12, hi - lo);
  return pts.map(([v, a]) => [w.level - w.width / 2 + ((v - lo) / span) * w.width, a] as [number, number]);
}

// Patient-orientation letters on the view's edges, following the camera.
function showOrientation(view: { right: number[]; up: number[]; forward: number[] }): void {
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

function takeVolumeInfo(result: any): void {
  if (Array.isArray(result?.extent)) app.extent = result.extent;
  if (Array.isArray(result?.center)) app.center = result.center;
  if (result?.histogram) app.histogram = result.histogram;
  if (Array.isArray(result?.range)) app.range = [result.range[0], result.range[1]];
  if (typeof result?.units === "string") app.units = result.units;
  fillWindowPresets();
  tfEditor.draw();
}

// A select shows `value`, adding it where the menu lacks it (a scene from a script may use any).
function showSelect(id: string, value: string): void {
  const sel = $<HTMLSelectElement>(id);
  if (![...sel.options].some((o) => o.value === value)) sel.add(new Option(value, value));
  sel.value = value;
}

// ---- window/level ---------------------------------------------------------------------------

function volumeInfo(): VolumeInfo {
  return { units: app.units, range: app.range, histogram: app.histogram };
}
function showWindow(w: Window | null): void {
  if (!w) return;
  const r = roundWindow(w, app.range);
  for (const [id, v] of [["ww", r.width], ["wl", r.level]] as const)
    if (document.activeElement !== $(id)) $<HTMLInputElement>(id).value = String(v);
}
// The window menu: an automatic window from the histogram, and for CT the usual CT windows (never
// a CT window on MRI).
function fillWindowPresets(): void {
  const sel = $<HTMLSelectElement>("window-preset");
  sel.innerHTML = "";
  sel.add(new Option("choose…", ""));
  sel.add(new Option("Auto (histogram)", "auto"));
  if (isCt(volumeInfo())) for (const w of CT_WINDOWS) sel.add(new Option(`${w.name} ${w.width}/${w.level}`, w.name));
}
function applyWindow(w: Window): Promise<any> {
  const width = Math.max(1e-3, w.width);
  showWindow({ width, level: w.level });
  return change("window", { width, level: w.level });
}
function applyWindowFields(): void {
  const width = +$<HTMLInputElement>("ww").value, level = +$<HTMLInputElement>("wl").value;
  if (!(width > 0) || !Number.isFinite(level)) {
    toast("The window's width must be a number above 0, and its level a number.");
    return;
  }
  void applyWindow({ width, level });
}

async function listVolumes(): Promise<void> {
  const r = await api.request("list_volumes");
  const vsel = $<HTMLSelectElement>("volume"), lsel = $<HTMLSelectElement>("labels");
  const keepV = vsel.value, keepL = lsel.value;
  vsel.innerHTML = "";
  lsel.innerHTML = '<option value="">none</option>';
  const menus = volumeMenus(r.volumes as VolumeListing[]);
  for (const [sel, groups] of [[vsel, menus.volumes], [lsel, menus.labels]] as const)
    for (const g of groups) {
      const og = document.createElement("optgroup");
      og.label = g.label;
      for (const it of g.items) og.append(new Option(it.text, it.value));
      sel.append(og);
    }
  if (keepV) vsel.value = keepV;
  if (keepL) lsel.value = keepL;
}

// Sends a request that changes the view, then refreshes the kept scene.
async function change(type: string, fields: Record<string, Json> = {}): Promise<any> {
  if (refuseOffline()) return null;
  try {
    const r = await api.request(type, fields);
    refreshSoon();
    return r;
  } catch (e) {
    say(e, type);
    return null;
  }
}

// ---- pointer and touch ------------------------------------------------------------------

const orbitAcc = new Coalescer(), panAcc = new Coalescer();
let zoomAcc = 1;
let framePending = false;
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
let windowDrag: Window | null = null; // the window a right- or ctrl-drag moves
const windowAcc = new Coalescer();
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
  if (mode === "window") windowDrag = null; // the scene, pushed after the last change, has it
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

function showSelected(part: number): void {
  app.selected = part;
  $("selected").textContent = part >= 0 ? app.parts[part]?.name ?? `part ${part}` : "none";
}

async function select(part: number): Promise<void> {
  showSelected(part);
  renderPartList();
  if (app.parts.length) await sendLayout();
}

async function cutAlongLine(a: [number, number], b: [number, number], r: DOMRect): Promise<void> {
  const s = await api.request("get_scene");
  const plane = planeFromLine(s.scene.camera, r.width, r.height, a, b);
  if (!plane) return;
  const cut = s.scene.cut ?? {}; // the live cut, if any: the new plane cuts its parts again
  cut.planes = [...(cut.planes ?? []), { point: [plane.point.x, plane.point.y, plane.point.z], normal: [plane.normal.x, plane.normal.y, plane.normal.z] }].slice(-12);
  await applyCut(cut);
}

// ---- controls ---------------------------------------------------------------------------

async function applyCut(cut: any): Promise<void> {
  const r = await change("cut", { cut });
  if (r) {
    showSelected(-1);
    await sendLayout();
    await refreshScene();
  }
}

function sendLayout(): Promise<any> {
  const layout: Record<string, Json> = {
    factor: +$<HTMLInputElement>("explode").value,
    explode: +$<HTMLInputElement>("k-explode").value,
    view: +$<HTMLInputElement>("k-view").value,
    spacing: +$<HTMLInputElement>("k-spacing").value,
    return: +$<HTMLInputElement>("k-return").value,
  };
  if (app.selected >= 0) layout.select = { part: app.selected };
  return change("layout", { layout, animation: 0.3 });
}

// The quality while moving: its preset, and the frame rate the server holds by lowering the
// resolution (the quality's target_fps; 0 keeps the preset's fixed scale).
function interactiveQuality(): { preset: string; target_fps?: number } {
  const q: { preset: string; target_fps?: number } = { preset: $<HTMLSelectElement>("quality").value };
  const fps = +$<HTMLSelectElement>("target-fps").value;
  if (fps > 0) q.target_fps = fps;
  return q;
}

function applyQuality(): Promise<any> {
  return change("quality", {
    interactive: interactiveQuality(),
    still: { preset: $<HTMLSelectElement>("still-quality").value },
  });
}

function renderPartList(): void {
  const list = $("part-list");
  const q = $<HTMLInputElement>("part-search").value;
  list.innerHTML = "";
  const shown = filterParts(app.parts, q).slice(0, 300);
  const looks = Array.isArray(app.scene?.parts) ? app.scene.parts : [];
  for (const p of shown) {
    const label = document.createElement("label");
    const box = document.createElement("input");
    box.type = "checkbox";
    box.checked = looks[p.part]?.visible !== false;
    box.addEventListener("change", () => void change("parts", { parts: [{ part: p.part, visible: box.checked }] }));
    label.append(box, ` ${p.name}`);
    if (p.part === app.selected) label.classList.add("sel");
    label.addEventListener("dblclick", () => void select(p.part));
    list.append(label);
  }
  list.querySelector(".sel")?.scrollIntoView({ block: "nearest" });
}

// Show all, hide all, isolate the selected part: one `parts` request for every part.
function setVisibility(visible: (part: number) => boolean): void {
  if (!app.parts.length) {
    toast("Cut the volume first (Cut slabs, Cut box or One part per label).");
    return;
  }
  void change("parts", { parts: app.parts.map((p) => ({ part: p.part, visible: visible(p.part) })) });
}
$("parts-all").addEventListener("click", () => setVisibility(() => true));
$("parts-none").addEventListener("click", () => setVisibility(() => false));
$("parts-isolate").addEventListener("click", () => {
  if (app.selected < 0) toast("Select a part first: click it in the view or double-click its name.");
  else setVisibility((p) => p === app.selected);
});

for (const name of TF_PRESETS) $<HTMLSelectElement>("preset").add(new Option(name, name));
$("preset").addEventListener("change", () => {
  const name = $<HTMLSelectElement>("preset").value;
  if (TF_PRESETS.includes(name)) void change("transfer_function", { transfer_function: { preset: name } });
});
$("apply-window").addEventListener("click", applyWindowFields);
for (const id of ["ww", "wl"])
  $(id).addEventListener("keydown", (e) => {
    if ((e as KeyboardEvent).key === "Enter") applyWindowFields();
  });
$("window-preset").addEventListener("change", () => {
  const sel = $<HTMLSelectElement>("window-preset");
  const ct = CT_WINDOWS.find((w) => w.name === sel.value);
  if (sel.value === "auto") void applyWindow(autoWindow(volumeInfo()));
  else if (ct) void applyWindow(ct);
  sel.value = "";
});
$("open").addEventListener("click", async () => {
  const name = $<HTMLSelectElement>("volume").value, labels = $<HTMLSelectElement>("labels").value;
  const r = await change("open_volume", labels ? { name, labels } : { name });
  if (r) takeVolumeInfo(r);
});
// The PACS study browser: search, pick a study, open one of its series (fetched by the server,
// with progress in the volume box).
function listButton(list: HTMLElement, text: string, onClick: () => void): void {
  const li = document.createElement("li"), b = document.createElement("button");
  b.type = "button";
  b.textContent = text;
  b.addEventListener("click", onClick);
  li.appendChild(b);
  list.appendChild(li);
}
$("pacs-search").addEventListener("click", async () => {
  const studies = $("pacs-studies"), series = $("pacs-series");
  studies.innerHTML = series.innerHTML = "";
  const q: Record<string, Json> = { level: "studies" };
  const patient = $<HTMLInputElement>("pacs-patient").value.trim(), date = $<HTMLInputElement>("pacs-date").value.trim();
  const modality = $<HTMLInputElement>("pacs-modality").value.trim().toUpperCase();
  if (patient) q.patient_id = patient;
  if (date) q.date = date;
  if (modality) q.modality = modality;
  try {
    const r = await api.request("pacs_search", q);
    if (!r.studies.length) studies.textContent = "no studies";
    for (const st of r.studies)
      listButton(studies, `${st.date || "?"} · ${st.modalities || "?"} · ${st.description || "(no description)"} · ${st.series} series`, async () => {
        series.innerHTML = "";
        try {
          const sr = await api.request("pacs_search", { level: "series", study: st.uid });
          for (const se of sr.series)
            listButton(series, `${se.modality} · ${se.description || "(no description)"} · ${se.instances} images`, async () => {
              const v = await change("open_volume", { name: se.name });
              if (v) takeVolumeInfo(v);
            });
        } catch (e) {
          say(e, "series");
        }
      });
  } catch (e) {
    say(e, "PACS");
  }
});
$("cut-none").addEventListener("click", async () => {
  await change("cut", { cut: null });
  await refreshScene();
});
$("cut-slabs").addEventListener("click", () => void applyCut({ slabs: { axis: $<HTMLSelectElement>("slab-axis").value, count: clamp(Math.round(+$<HTMLInputElement>("slab-count").value), 1, 256) } }));
$("cut-labels").addEventListener("click", () => void applyCut({ labels: true }));
$("cut-box").addEventListener("click", async () => {
  // A box about the volume's centre, `size` percent of its extent, cut away (the box hidden).
  const k = clamp(+$<HTMLInputElement>("box-size").value, 5, 100) / 100;
  await applyCut({ box: { center: app.center, size: app.extent.map((e) => Math.max(1, e * k)) } });
  await change("parts", { parts: [{ part: 0, visible: false }], context_opacity: 0 });
});
$("part-search").addEventListener("input", renderPartList);
$("context").addEventListener("change", () => void change("parts", { context_opacity: +$<HTMLInputElement>("context").value }));
for (const id of ["explode", "k-explode", "k-view", "k-spacing", "k-return"])
  $(id).addEventListener("input", () => {
    $("explode-out").textContent = (+$<HTMLInputElement>("explode").value).toFixed(2);
    if (!app.parts.length) return;
    void sendLayout();
  });
$("deselect").addEventListener("click", () => void select(-1));
$("quality").addEventListener("change", () => void applyQuality());
$("still-quality").addEventListener("change", () => void applyQuality());
$("target-fps").addEventListener("change", () => void applyQuality());
$("measure-tool").addEventListener("click", () => setTool(tool === "measure" ? null : "measure"));
$("plane-tool").addEventListener("click", () => setTool(tool === "plane" ? null : "plane"));
// A file the browser saves (an exported image, the scene).
function download(blob: Blob, name: string): void {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  a.click();
  window.setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}
// Save image: the server renders the scene at the still quality at the chosen size (an export,
// PROTOCOL.md `still`), sent as one frame that is saved, never drawn.
let maxExportPixels = 4096 * 4096;
function fillExportSizes(): void {
  const sel = $<HTMLSelectElement>("export-size");
  const keep = sel.selectedIndex;
  sel.innerHTML = "";
  for (const o of exportSizes(canvas.width, canvas.height, maxExportPixels)) {
    const opt = document.createElement("option");
    opt.value = `${o.width}x${o.height}`;
    opt.textContent = o.label;
    sel.append(opt);
  }
  sel.selectedIndex = Math.max(0, Math.min(keep, sel.options.length - 1));
}
$("export").addEventListener("click", async () => {
  if (refuseOffline()) return;
  const [width, height] = $<HTMLSelectElement>("export-size").value.split("x").map(Number);
  try {
    $("export").setAttribute("aria-busy", "true");
    await api.request("still", { width, height, format: $<HTMLSelectElement>("export-format").value });
  } catch (e) {
    $("export").removeAttribute("aria-busy");
    say(e, "export");
  }
});
function saveExport(h: FrameHeader, bytes: Uint8Array): void {
  $("export").removeAttribute("aria-busy");
  const name = String(app.scene?.volume ?? "cutaway").split(/[\\/]/).pop()!.replace(/\.(nii|nrrd|mha|mhd|dcm)(\.gz)?$/i, "").replace(/[^\w.-]+/g, "_");
  download(new Blob([bytes as BlobPart], { type: h.png ? "image/png" : "image/jpeg" }), `${name || "cutaway"}-${h.width}x${h.height}.${h.png ? "png" : "jpg"}`);
}
$("save").addEventListener("click", async () => {
  const s = await api.request("get_scene");
  download(new Blob([JSON.stringify(s.scene, null, 2)], { type: "application/json" }), "cutaway-scene.json");
});
$("restore").addEventListener("change", async () => {
  const file = $<HTMLInputElement>("restore").files?.[0];
  if (!file) return;
  try {
    const scene = JSON.parse(await file.text());
    takeVolumeInfo(await change("set_scene", { scene }));
    sendSize();
    await refreshScene();
  } catch (e) {
    say(e, "restore");
  }
});
// The panel folds away (by default on a phone-sized window, where it then opens over the view).
function setPanel(open: boolean): void {
  $("app").classList.toggle("collapsed", !open);
  $("panel-toggle").setAttribute("aria-expanded", String(open));
}
setPanel(!window.matchMedia("(max-width: 700px)").matches);
$("panel-toggle").addEventListener("click", () => setPanel($("app").classList.contains("collapsed")));

const help = $<HTMLDialogElement>("help");
$("help-button").addEventListener("click", () => help.showModal());

window.addEventListener("keydown", (e) => {
  const t = e.target as HTMLElement;
  if (t && (t.tagName === "INPUT" || t.tagName === "SELECT" || t.tagName === "TEXTAREA") && t !== canvas) return;
  const step = 5;
  const k = e.key;
  if (k !== "?" && k !== "Escape" && k !== "Tab" && refuseOffline()) return;
  if (k === "?") help.open ? help.close() : help.showModal();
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
    const el = $<HTMLInputElement>("explode");
    el.value = String(clamp(+el.value + (e.shiftKey ? -0.1 : 0.1), 0, 1));
    el.dispatchEvent(new Event("input"));
  } else if (k === "p" || k === "P") setTool(tool === "plane" ? null : "plane");
  else if (k === "m" || k === "M") setTool(tool === "measure" ? null : "measure");
  else if (k === "Escape" && tool) setTool(null);
  else if (k === "s" || k === "S") api.fire("still");
  else return;
  e.preventDefault();
});

// ---- transfer-function editor (tf-editor.ts): its points are the session's opacity ------------

const tfEditor = new OpacityEditor($<HTMLCanvasElement>("tf-editor"), app, () => {
  const cur = app.scene?.transfer_function;
  if (!cur) return;
  void change("transfer_function", { transfer_function: { ...cur, opacity: app.opacity, window: null } });
});

// This tab's scene from before a reload is restored on first connect only when asked (?restore=1);
// reconnects always restore the session's scene.
if (new URLSearchParams(location.search).get("restore") === "1") {
  try {
    const s = sessionStorage.getItem("cutaway.scene");
    if (s) app.scene = JSON.parse(s);
  } catch {
    /* ignore */
  }
}
connect();
