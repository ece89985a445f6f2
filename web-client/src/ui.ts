// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The page's few shared words with its user: an element by id, a message at the view's foot
// (plain words, the server's own text on hover), an error said plainly, a file saved.

import { ServerError } from "./protocol.js";
import { plainError } from "./controls.js";
import { app } from "./store.js";

export const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;

let toastTimer = 0;
export function toast(text: string, detail = ""): void {
  const t = $("toast");
  t.textContent = text;
  t.title = detail;
  t.hidden = false;
  app.errors.push(detail ? `${text} (${detail})` : text);
  window.clearTimeout(toastTimer);
  toastTimer = window.setTimeout(() => (t.hidden = true), 5000);
}

// An error of a request, said plainly (a server's error by its code; a dropped connection as such).
export function say(e: unknown, what = ""): void {
  if (e instanceof ServerError) {
    const p = plainError(e.reply.code, e.reply.field, e.reply.message);
    toast(p.text, what ? `${what}: ${p.detail}` : p.detail);
  } else toast(`${what ? what + ": " : ""}${(e as Error).message}`);
}

// A file the browser saves (an exported image, the scene).
export function download(blob: Blob, name: string): void {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  a.click();
  window.setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

// A select shows `value`, adding it where the menu lacks it (a scene from a script may use any).
export function showSelect(id: string, value: string): void {
  const sel = $<HTMLSelectElement>(id);
  if (![...sel.options].some((o) => o.value === value)) sel.add(new Option(value, value));
  sel.value = value;
}
