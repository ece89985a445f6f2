// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The connection: one WebSocket to cutaway-server, reconnected with backoff (the scene restored),
// moved when the server drains; requests matched to replies (protocol.ts), events into the store,
// frames to frames.ts. change() is how every control asks for a change.

import { Json, PROTOCOL_VERSION, Requests, ServerError } from "./protocol.js";
import { SESSION_PARAM, backoffMs, moveDelayMs, newSessionKey } from "./state.js";
import { plainError } from "./controls.js";
import { app, keepScene, takeVolumeInfo } from "./store.js";
import { $, say, toast } from "./ui.js";

// What the rest of the page does at the connection's steps (main.ts wires them).
export interface ConnectionHooks {
  frame(buf: ArrayBuffer): void;
  view(view: { right: number[]; up: number[]; forward: number[] }): void; // an ack's camera axes
  opened(hello: any): Promise<void>; // after hello, before a reconnect's restore
  restored(): void; // after the restore's set_scene
  ready(): Promise<void>; // after the restore: the session's own settings
}

let ws: WebSocket | null = null;
export let api = new Requests(() => {});
let hooks: ConnectionHooks;
let attempt = 0;
let moving = false; // closing on purpose to move the session to another server
let sceneEvents = false; // the server pushes the scene (hello's capabilities)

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

export function isOpen(): boolean {
  return app.connected || ws?.readyState === WebSocket.OPEN;
}

function wsUrl(): string {
  const token = new URLSearchParams(location.search).get("token");
  const proto = location.protocol === "https:" ? "wss" : "ws";
  return `${proto}://${location.host}/ws?${SESSION_PARAM}=${sessionKey}${token ? `&token=${encodeURIComponent(token)}` : ""}`;
}

function setConn(text: string): void {
  $("st-conn").textContent = text;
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
export function refuseOffline(): boolean {
  if (app.connected) return false;
  toast("Not connected: nothing is sent until the connection is back.");
  return true;
}

export function connect(h: ConnectionHooks): void {
  hooks = h;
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
    else hooks.frame(ev.data as ArrayBuffer);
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
    window.setTimeout(() => connect(hooks), delay);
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
    app.maxExportPixels = +(hello.limits?.max_export_pixels ?? 0) || 4096 * 4096;
    if (attempt > 0) app.reconnects++;
    attempt = 0;
    setConn("connected");
    setOffline(null);
    await hooks.opened(hello);
    if (restoring) {
      takeVolumeInfo(await api.request("set_scene", { scene: keep }));
      hooks.restored();
    }
    app.restoring = false;
    await hooks.ready();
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
  if (r.type === "ack" && r.result?.view) hooks.view(r.result.view);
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

// ---- the scene as the server has it -------------------------------------------------------

// The server pushes the scene after each change (`scene` events, asked for in hello); a server
// without them is asked for it 400 ms after a change.
let refreshTimer = 0;
export function refreshSoon(): void {
  if (sceneEvents) return;
  window.clearTimeout(refreshTimer);
  refreshTimer = window.setTimeout(() => void refreshScene(), 400);
}

export async function refreshScene(): Promise<void> {
  try {
    const r = await api.request("get_scene");
    keepScene(r.scene);
  } catch (e) {
    // Before any volume is open (a server without a start scene) there is no scene to keep.
    if (e instanceof ServerError && !e.message.includes("no volume open")) say(e);
  }
}

// Sends a request that changes the view; the store hears of the new scene.
export async function change(type: string, fields: Record<string, Json> = {}): Promise<any> {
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
