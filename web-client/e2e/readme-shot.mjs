// SPDX-License-Identifier: Apache-2.0
// The README's screenshot: the web client showing AAL (116 labels) over Colin27 (mricron-data),
// one part per label, coloured by label, exploded, driven through the controls as a user would.
// Usage: node e2e/readme-shot.mjs [cutaway-server] [out.png]
import { chromium } from "playwright-core";
import { spawn } from "node:child_process";
import path from "node:path";
import { fileURLToPath } from "node:url";

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../..");
const bin = process.argv[2] ?? path.join(root, "build/tools/cutaway-server");
const out = process.argv[3] ?? path.join(root, "docs/images/client-aal-exploded.png");
const port = 18000 + Math.floor(Math.random() * 1000);
const server = spawn(bin, ["--port", String(port), "--backend", process.env.BACKEND ?? "auto", "--web-root", path.join(root, "web-client/public"),
  "--data", "/usr/share/mricron/templates", "--scene", path.join(root, "protocol/examples/demo_scene.json")], { stdio: "inherit" });
await new Promise((r) => setTimeout(r, 1500));
const browser = await chromium.launch({ executablePath: "/usr/bin/chromium", args: ["--no-sandbox"] });
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForFunction(() => window.__cutaway?.framesDrawn > 0, null, { timeout: 60000 });
  await page.locator("#volume").selectOption("ch2.nii.gz");
  await page.locator("#labels").selectOption("aal.nii.gz");
  await page.locator("#open").click();
  await page.waitForFunction(() => window.__cutaway.histogram?.lo !== undefined && window.__cutaway.scene?.volume === "ch2.nii.gz", null, { timeout: 60000 });
  await page.locator("#preset").selectOption("MR-Default");
  await page.locator("#cut-labels").click();
  await page.waitForFunction(() => window.__cutaway.parts.length > 100, null, { timeout: 60000 });
  await page.locator("#part-colors").check(); // every region its own colour (the palette: aal.nii.txt has none)
  await page.locator("#context").fill("0.15");
  await page.locator("#context").dispatchEvent("change");
  await page.locator("#progress").fill("0.8");
  await page.waitForTimeout(1000);
  await page.locator("#view").focus();
  await page.keyboard.press("r"); // reset the camera: frames the exploded parts
  await page.locator("#part-search").fill("hippocampus");
  await page.locator("#part-list label").first().dblclick(); // selects Hippocampus_L: highlighted in the list
  await page.waitForTimeout(1500);
  await page.waitForFunction(() => window.__cutaway.lastHeader?.still, null, { timeout: 60000 });
  await page.waitForTimeout(2500);
  await page.screenshot({ path: out });
  console.log(`wrote ${out}`);
} finally {
  await browser.close();
  server.kill("SIGTERM");
}
