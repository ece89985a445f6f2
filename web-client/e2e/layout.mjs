// SPDX-License-Identifier: Apache-2.0
// End-to-end test of the page's layout (issue 21) in Debian's Chromium against the real
// cutaway-server (CPU backend), at 1280x800, 800x600 and a phone's 390x844: the view's share of
// the width (all of it on the phone, the panel folded away and opening over the view; at least
// 60 % at 800x600), and no text over another or over an orientation letter (status, toast,
// offline banner, the four letters). Screenshots of each to $CUTAWAY_E2E_OUT; with
// CUTAWAY_DOC_IMAGES=DIR the 800x600 and phone ones also go to DIR (docs/images).
// Usage: node e2e/layout.mjs [path/to/cutaway-server]
import { chromium } from "playwright-core";
import { copyFileSync, mkdirSync } from "node:fs";
import path from "node:path";
import { freePort, root, startServer, stopServer } from "./harness.mjs";

const serverBin = process.argv[2] ?? path.join(root, "build/tools/cutaway-server");
const out = process.env.CUTAWAY_E2E_OUT ?? path.join(root, "out/e2e");
mkdirSync(out, { recursive: true });
let failures = 0;
const check = (ok, what) => {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) failures++;
};

// The boxes of the texts over the view, with a toast and the offline banner shown at their
// longest (their layout is what is tested, not what triggers them).
const boxes = (page) => page.evaluate(() => {
  const toast = document.getElementById("toast"), offline = document.getElementById("offline");
  const refining = document.getElementById("refining");
  toast.hidden = false;
  refining.hidden = false;
  toast.textContent = "That is more than this server renders: choose a smaller size, a lower quality or fewer parts.";
  offline.hidden = false;
  offline.textContent = "Connection lost: reconnecting (try 3). The view is paused; changes are not sent until it is back.";
  const r = (id) => {
    const b = document.getElementById(id).getBoundingClientRect();
    return { id, x0: b.left, y0: b.top, x1: b.right, y1: b.bottom };
  };
  const all = ["status", "toast", "offline", "refining", "orient-top", "orient-bottom", "orient-left", "orient-right", "orient-cube"].map(r);
  toast.hidden = offline.hidden = refining.hidden = true;
  return all;
});
const overlaps = (a, b) => a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;

const port = await freePort();
const server = await startServer(serverBin, port);
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium", args: ["--no-sandbox"] });
try {
  for (const [w, h, name, minShare] of [[1280, 800, "desktop-1280x800", 0.7], [800, 600, "desktop-800x600", 0.6], [390, 844, "phone-390x844", 1]]) {
    const page = await browser.newPage({ viewport: { width: w, height: h } });
    page.on("pageerror", (e) => {
      console.log(`page error: ${e.message}`);
      failures++;
    });
    await page.goto(`http://127.0.0.1:${port}/`);
    await page.waitForFunction(() => window.__cutaway?.framesDrawn > 0 && window.__cutaway.lastHeader?.still, null, { timeout: 60000 });
    await page.waitForTimeout(500);
    const view = await page.locator("#view").boundingBox();
    check(view.width >= minShare * w - 1, `${name}: the view takes ${((100 * view.width) / w).toFixed(0)} % of the width (at least ${minShare * 100} %)`);
    const b = await boxes(page);
    const hits = [];
    for (let i = 0; i < b.length; i++)
      for (let j = i + 1; j < b.length; j++) if (overlaps(b[i], b[j])) hits.push(`${b[i].id} over ${b[j].id}`);
    check(hits.length === 0, `${name}: no text covers another or a letter${hits.length ? ` (${hits.join(", ")})` : ""}`);
    const shot = path.join(out, `layout-${name}.png`);
    await page.screenshot({ path: shot });
    if (name.startsWith("phone")) {
      const hidden = await page.locator("#controls").isHidden();
      check(hidden, "phone: the panel starts folded away");
      await page.locator("#panel-toggle").click();
      const panel = await page.locator("#controls").boundingBox();
      check(panel && panel.width <= w && panel.x + panel.width <= w + 1, `phone: the panel opens over the view, within the screen (${panel?.width.toFixed(0)} px)`);
      const viewAfter = await page.locator("#view").boundingBox();
      check(Math.abs(viewAfter.width - view.width) < 1, "phone: opening the panel leaves the view's size (no re-render at another size)");
      await page.screenshot({ path: path.join(out, `layout-${name}-panel.png`) });
      if (process.env.CUTAWAY_DOC_IMAGES) copyFileSync(path.join(out, `layout-${name}-panel.png`), path.join(process.env.CUTAWAY_DOC_IMAGES, `client-${name}-panel.png`));
    }
    if (process.env.CUTAWAY_DOC_IMAGES && !name.includes("1280")) copyFileSync(shot, path.join(process.env.CUTAWAY_DOC_IMAGES, `client-${name}.png`));
    await page.close();
  }
} finally {
  await browser.close();
  await stopServer(server);
}
console.log(failures ? `layout e2e: ${failures} check(s) failed` : "layout e2e: all checks passed");
process.exit(failures ? 1 : 0);
