// SPDX-License-Identifier: Apache-2.0
// The web client's study browser in Debian's Chromium against a running cutaway-server that has
// a PACS (tests/test_pacs.py starts Orthanc and the server, then this): search by patient ID,
// pick the study, open its series; the volume shows. Usage: node e2e/pacs.mjs URL PATIENT_ID
// [SCREENSHOT]. Exit 0 when every check passes.
import { chromium } from "playwright-core";
import { canvasInfo } from "./view.mjs";

const [url, patient, shot] = process.argv.slice(2);
let failures = 0;
const check = (ok, what) => {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) failures++;
};
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium", args: ["--no-sandbox"] });
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 700 } });
  page.on("pageerror", (e) => check(false, `page error: ${e.message}`));
  await page.goto(url);
  await page.waitForSelector("#pacs:not([hidden])", { timeout: 20000 });
  check(true, "the study browser shows (the server has a PACS)");
  await page.fill("#pacs-patient", patient);
  await page.click("#pacs-search");
  await page.waitForSelector("#pacs-studies button", { timeout: 20000 });
  const studies = await page.locator("#pacs-studies button").count();
  check(studies === 1, `one study for the patient (${studies})`);
  await page.click("#pacs-studies button");
  await page.waitForSelector("#pacs-series button", { timeout: 20000 });
  const series = await page.locator("#pacs-series button").first().textContent();
  check(series.startsWith("CT"), `its series listed (${series})`);
  const before = await page.evaluate(() => window.__cutaway.framesDrawn);
  await page.click("#pacs-series button");
  await page.waitForFunction((n) => window.__cutaway.framesDrawn > n, before, { timeout: 30000 });
  // CT5N spans -888 to 85 HU: lung and soft tissue, which CT-Lung shows.
  await page.selectOption("#preset", "CT-Lung");
  await page.waitForTimeout(1500);
  const { lit } = await canvasInfo(page);
  check(lit > 0.01, `the fetched series is drawn (${(lit * 100).toFixed(1)} % of the view lit)`);
  if (shot) await page.screenshot({ path: shot });
} finally {
  await browser.close();
}
console.log(failures ? `pacs e2e: ${failures} failed` : "pacs e2e: all checks passed");
process.exit(failures ? 1 : 0);
