// SPDX-License-Identifier: Apache-2.0
// End-to-end test of the web client in Debian's Chromium against the real cutaway-server (CPU
// backend): the demo scene shows; a drag changes the image; the explode slider separates the
// parts; a preset changes the look; a click selects a part; the server restarts and the client
// reconnects with its scene. Screenshots go to $CUTAWAY_E2E_OUT (default ../out/e2e).
// Usage: node e2e/e2e.mjs [path/to/cutaway-server]
import { chromium } from "playwright-core";
import { mkdirSync, readFileSync } from "node:fs";
import path from "node:path";
import { freePort, root, startServer as start, stopServer } from "./harness.mjs";
import { canvasInfo, difference, litPixelNearCentre, settle } from "./view.mjs";

const serverBin = process.argv[2] ?? path.join(root, "build/tools/cutaway-server");
const out = process.env.CUTAWAY_E2E_OUT ?? path.join(root, "out/e2e");
mkdirSync(out, { recursive: true });
const startServer = (port) => start(serverBin, port);

let failures = 0;
function check(cond, what) {
  console.log(`${cond ? "ok  " : "FAIL"} ${what}`);
  if (!cond) failures++;
}


const port = await freePort();
let server = await startServer(port);
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium", args: ["--no-sandbox"] });
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 700 } });
  page.on("pageerror", (e) => {
    console.log(`page error: ${e.message}`);
    failures++;
  });
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForFunction(() => window.__cutaway?.framesDrawn > 0, null, { timeout: 30000 });
  await settle(page);
  await page.screenshot({ path: path.join(out, "1-demo.png") });
  const demo = await canvasInfo(page);
  check(demo.lit > 0.05, `the demo scene is shown (${(demo.lit * 100).toFixed(1)} % of the view lit)`);
  check(await page.evaluate(() => window.__cutaway.parts.length) === 8, "the demo's 8 parts are listed");
  const orientation = () =>
    page.evaluate(() => ["top", "bottom", "left", "right"].map((e) => document.getElementById(`orient-${e}`).textContent));
  const o1 = await orientation();
  check(o1.every((t) => /^[LRAPSI]{1,3}$/.test(t)) && o1[0].startsWith("S") && o1[1].startsWith("I"),
    `patient orientation on the view's edges, head up (top bottom left right: ${o1.join(" ")})`);

  // Drag to rotate.
  const box = await page.locator("#view").boundingBox();
  const cx = box.x + box.width / 2, cy = box.y + box.height / 2;
  await page.mouse.move(cx, cy);
  await page.mouse.down();
  for (let i = 1; i <= 10; ++i) await page.mouse.move(cx + i * 12, cy + i * 3);
  await page.mouse.up();
  await settle(page);
  const dragged = await canvasInfo(page);
  check(difference(demo, dragged) > 0.02, `a drag changes the image (mean difference ${difference(demo, dragged).toFixed(3)})`);
  const o2 = await orientation();
  check(o2.join(" ") !== o1.join(" ") && o2.every((t) => /^[LRAPSI]{1,3}$/.test(t)),
    `the orientation labels follow the camera (${o1.join(" ")} -> ${o2.join(" ")})`);
  await page.screenshot({ path: path.join(out, "2-dragged.png") });

  // Explode: at 0 the parts are together, at 1 they separate (the laid-out offsets grow).
  const layoutProgress = () => page.evaluate(() => window.__cutaway.scene?.layout?.progress ?? -1);
  await page.locator("#progress").fill("0");
  await settle(page);
  const together = await canvasInfo(page);
  await page.screenshot({ path: path.join(out, "3-explode-0.png") });
  await page.locator("#progress").fill("1");
  await settle(page);
  const apart = await canvasInfo(page);
  await page.screenshot({ path: path.join(out, "4-explode-1.png") });
  check(difference(together, apart) > 0.02, `the explode slider moves the parts (difference ${difference(together, apart).toFixed(3)})`);
  check((await layoutProgress()) === 1, "the session's layout progress is 1");

  // A preset.
  await page.locator("#preset").selectOption("CT-Bone");
  await settle(page);
  const bone = await canvasInfo(page);
  check(difference(apart, bone) > 0.01, `a preset changes the look (difference ${difference(apart, bone).toFixed(3)})`);
  await page.screenshot({ path: path.join(out, "5-preset.png") });

  // Click a part: the lit pixel nearest the centre.
  const target = await litPixelNearCentre(page);
  check(target !== null, "a lit pixel to click");
  if (target) {
    await page.mouse.click(box.x + target[0] * box.width, box.y + target[1] * box.height);
    await page.waitForFunction(() => window.__cutaway.selected >= 0, null, { timeout: 10000 }).catch(() => {});
    const sel = await page.evaluate(() => window.__cutaway.selected);
    check(sel >= 0, `a click selects the part under it (part ${sel}: ${await page.locator("#selected").textContent()})`);
    await settle(page);
    await page.screenshot({ path: path.join(out, "6-selected.png") });
  }

  // Save image: the server renders the scene at twice the view's pixels as a PNG; it downloads
  // and is never drawn (the view's frame stays the view's size).
  const sizes = await page.locator("#export-size option").evaluateAll((os) => os.map((o) => o.value));
  const canvasPx = await page.evaluate(() => [document.getElementById("view").width, document.getElementById("view").height]);
  check(sizes[0] === `${canvasPx[0]}x${canvasPx[1]}` && sizes.includes(`${2 * canvasPx[0]}x${2 * canvasPx[1]}`),
    `Save image offers the view's size and twice it (${sizes.join(", ")})`);
  await page.locator("#export-size").selectOption(`${2 * canvasPx[0]}x${2 * canvasPx[1]}`);
  await page.locator("#export-format").selectOption("png");
  const [download] = await Promise.all([page.waitForEvent("download", { timeout: 60000 }), page.locator("#export").click()]);
  const file = path.join(out, "export.png");
  await download.saveAs(file);
  const png = readFileSync(file);
  const ihdr = png.length > 24 ? [png.readUInt32BE(16), png.readUInt32BE(20)] : [];
  check(png.subarray(0, 8).equals(Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a])) && ihdr[0] === 2 * canvasPx[0] && ihdr[1] === 2 * canvasPx[1],
    `Save image downloads a PNG of ${ihdr.join("x")} (${download.suggestedFilename()}, ${png.length} bytes)`);
  const viewAfter = await page.evaluate(() => [window.__cutaway.lastHeader.width, window.__cutaway.lastHeader.exported]);
  check(viewAfter[0] === canvasPx[0] && !viewAfter[1], "the export is not drawn: the view's frame is still the view's size");

  // Restart the server: SIGTERM drains it; the client, told so, moves its session (it closes
  // itself, so the drain ends early), reconnects to the new server and restores its scene.
  const before = await canvasInfo(page);
  const key = await page.evaluate(() => window.__cutawaySession);
  check(/^[A-Za-z0-9_-]{22}$/.test(key ?? ""), `the page has a session key (${key})`);
  const t0 = Date.now();
  const old = server;
  await stopServer(server);
  check(Date.now() - t0 < 10000 && old.log.includes("drained: 0 session(s) left"),
    `the drain ends once the client has moved (${((Date.now() - t0) / 1000).toFixed(1)} s of 15)`);
  await page.waitForFunction(() => !window.__cutaway.connected, null, { timeout: 10000 });
  await page.waitForTimeout(300);
  const offline = await page.evaluate(() => ({
    banner: !document.getElementById("offline").hidden && document.getElementById("offline").textContent,
    dimmed: document.body.classList.contains("offline"),
    disabled: [...document.querySelectorAll("#controls fieldset")].every((f) => f.disabled),
  }));
  check(offline.banner && offline.dimmed && offline.disabled,
    `while the server is away: a banner ("${offline.banner}"), the view dimmed, the controls disabled`);
  await page.locator("#view").press("ArrowLeft");
  const refused = await page.evaluate(() => document.getElementById("toast").textContent);
  check(/not connected/i.test(refused), `a key pressed while offline is refused visibly ("${refused}")`);
  server = await startServer(port);
  await page.waitForFunction(() => window.__cutaway.connected && window.__cutaway.reconnects >= 1, null, { timeout: 30000 });
  await settle(page, 2500);
  const after = await canvasInfo(page);
  const back = await page.evaluate(() => document.getElementById("offline").hidden && !document.body.classList.contains("offline") &&
    [...document.querySelectorAll("#controls fieldset")].every((f) => !f.disabled));
  check(back, "once reconnected the banner is gone and the controls work again");
  await page.screenshot({ path: path.join(out, "7-reconnected.png") });
  check(difference(before, after) < 0.02, `after a restart the client restores its scene (difference ${difference(before, after).toFixed(3)})`);
  const tf = await page.evaluate(async () => window.__cutaway.scene?.transfer_function?.name ?? "");
  check(/bone/i.test(tf), `the restored transfer function is the chosen preset (${tf})`);
  const menus = await page.evaluate(() => [document.getElementById("preset").value, document.getElementById("still-quality").value]);
  check(menus[0] === tf && menus[1] === "high", `after the reconnect the menus show the restored scene (preset ${menus[0]}, at rest ${menus[1]})`);
  check((await page.evaluate(() => window.__cutawaySession)) === key, "the session key stays the same across the reconnect");
} finally {
  await browser.close();
  await stopServer(server);
}
console.log(failures ? `e2e: ${failures} check(s) failed` : "e2e: all checks passed");
process.exit(failures ? 1 : 0);
