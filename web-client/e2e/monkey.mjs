// SPDX-License-Identifier: Apache-2.0
// The browser monkey (issue 20): random clicks, drags, double-clicks, wheel turns, keys and
// control changes in Debian's Chromium on the demo scene, against the real cutaway-server (CPU
// backend), seeded. It fails on any page error, on a server that ended or stopped answering
// /healthz, and on a client that no longer shows frames after the storm (one orbit must still
// bring one). Screenshot at the end in $CUTAWAY_E2E_OUT (default out/e2e).
// Usage: node e2e/monkey.mjs [path/to/cutaway-server] [SECONDS (default 300)] [SEED (default 20)]
import { chromium } from "playwright-core";
import { mkdirSync } from "node:fs";
import path from "node:path";
import { freePort, root, startServer, stopServer } from "./harness.mjs";

const serverBin = process.argv[2] ?? path.join(root, "build/tools/cutaway-server");
const seconds = Number(process.argv[3] ?? 300);
let seed = Number(process.argv[4] ?? 20) >>> 0;
const out = process.env.CUTAWAY_E2E_OUT ?? path.join(root, "out/e2e");
mkdirSync(out, { recursive: true });

// mulberry32: a small seeded generator, so that a failing run can be replayed.
function random() {
  seed = (seed + 0x6d2b79f5) >>> 0;
  let t = seed;
  t = Math.imul(t ^ (t >>> 15), t | 1);
  t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
  return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
}
const pick = (a) => a[Math.floor(random() * a.length)];

let failures = 0;
const check = (ok, what) => {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) failures++;
};

const KEYS = ["ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown", "+", "-", "=", "_", "r", "R", "p", "P", "e", "E",
  "s", "S", "1", "?", "Escape", "Tab", "Delete", "Backspace", "Enter", " "];
// Controls a user would not use blindly: Save opens a download, the PACS form has no PACS here.
const SKIP = new Set(["save", "pacs-search"]);

const port = await freePort();
const server = await startServer(serverBin, port);
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium", args: ["--no-sandbox"] });
const counts = {};
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 700 } });
  page.on("pageerror", (e) => check(false, `page error: ${e.message}`));
  page.on("dialog", (d) => d.dismiss().catch(() => {}));
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForFunction(() => window.__cutaway?.framesDrawn > 0, null, { timeout: 30000 });
  const box = await page.locator("#view").boundingBox();
  const at = () => [box.x + random() * box.width, box.y + random() * box.height];
  const end = Date.now() + seconds * 1000;
  while (Date.now() < end && server.exitCode === null) {
    const what = pick(["drag", "drag", "drag", "wheel", "click", "dblclick", "key", "key", "control", "control", "control"]);
    counts[what] = (counts[what] ?? 0) + 1;
    try {
      if (what === "drag") {
        const [x, y] = at();
        const mods = pick([[], [], ["Shift"], ["Control"]]);
        for (const m of mods) await page.keyboard.down(m);
        await page.mouse.move(x, y);
        // The button pressed is the one released: a middle or right button left down made every
        // later left press a chord (no pointerdown), as no user's hand does for long.
        const button = pick(["left", "left", "right", "middle"]);
        await page.mouse.down({ button });
        const n = 2 + Math.floor(random() * 12);
        for (let i = 1; i <= n; ++i) await page.mouse.move(x + (random() - 0.5) * 300, y + (random() - 0.5) * 300);
        await page.mouse.up({ button });
        for (const m of mods) await page.keyboard.up(m);
      } else if (what === "wheel") {
        const [x, y] = at();
        await page.mouse.move(x, y);
        await page.mouse.wheel(0, (random() - 0.5) * 2000);
      } else if (what === "click" || what === "dblclick") {
        const [x, y] = at();
        await page.mouse[what](x, y);
      } else if (what === "key") {
        await page.locator(pick(["#view", "body"])).focus().catch(() => {});
        await page.keyboard.press(pick(KEYS));
      } else {
        // A control of the side panel: a button, a select's option, a slider or a number.
        const controls = await page.evaluate((skip) => {
          const list = [];
          document.querySelectorAll("#controls button, #controls select, #controls input").forEach((e) => {
            if (!e.id || skip.includes(e.id) || e.disabled || e.offsetParent === null) return;
            list.push({ id: e.id, tag: e.tagName, type: e.type, min: e.min, max: e.max,
              options: e.tagName === "SELECT" ? Array.from(e.options).map((o) => o.value) : [] });
          });
          return list;
        }, [...SKIP]);
        if (!controls.length) continue;
        const c = pick(controls);
        const el = page.locator(`#${c.id}`);
        if (c.tag === "BUTTON") await el.click({ timeout: 2000 });
        else if (c.tag === "SELECT" && c.options.length) await el.selectOption(pick(c.options), { timeout: 2000 });
        else if (c.type === "range" || c.type === "number") {
          const lo = Number(c.min || -1000), hi = Number(c.max || 1000);
          const v = random() < 0.1 ? pick(["", "-1e9", "1e9", "abc", "0"]) : String(lo + random() * (hi - lo));
          await el.fill(v, { timeout: 2000 }).catch(() => {});
          await el.dispatchEvent("change").catch(() => {});
        } else if (c.type === "checkbox") await el.click({ timeout: 2000 });
        else if (c.type === "text" || c.type === "search" || c.type === "") await el.fill(pick(["", "a", "37", "<b>x</b>", "é".repeat(40)]), { timeout: 2000 });
      }
    } catch (e) {
      // An element that went away under the monkey (a part list re-drawn) is no failure; the
      // page's own errors are caught by pageerror.
      counts.missed = (counts.missed ?? 0) + 1;
    }
    if (random() < 0.3) await page.waitForTimeout(Math.floor(random() * 150));
  }
  console.log(`monkey: ${JSON.stringify(counts)} in ${seconds} s, seed ${process.argv[4] ?? 20}`);
  check(server.exitCode === null, "the server is still running");
  const health = await fetch(`http://127.0.0.1:${port}/healthz`).then((r) => r.status).catch(() => 0);
  check(health === 200, `the server is healthy (/healthz ${health})`);
  // The client still works: wait for it to connect (it may have been told to reconnect), then
  // one orbit brings a new frame.
  await page.keyboard.press("Escape").catch(() => {});
  const connected = await page.waitForFunction(() => window.__cutaway.connected, null, { timeout: 20000 }).then(() => true, () => false);
  check(connected, "the client is connected after the storm");
  const before = await page.evaluate(() => window.__cutaway.framesDrawn);
  const [x, y] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(x, y);
  await page.mouse.down();
  for (let i = 1; i <= 6; ++i) await page.mouse.move(x + i * 15, y);
  await page.mouse.up();
  const drew = await page.waitForFunction((n) => window.__cutaway.framesDrawn > n, before, { timeout: 30000 }).then(() => true, () => false);
  check(drew, "an orbit after the storm brings a new frame");
  await page.screenshot({ path: path.join(out, "monkey-end.png") });
} finally {
  await browser.close();
  await stopServer(server);
}
console.log(failures ? `monkey: ${failures} check(s) failed` : "monkey: all checks passed");
process.exit(failures ? 1 : 0);
