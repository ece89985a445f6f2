// SPDX-License-Identifier: Apache-2.0
// End-to-end test of what the panel shows (issue 21) in Debian's Chromium against the real
// cutaway-server (CPU backend): after connecting to the demo scene, after a window/level drag,
// after typed window fields and Enter, and after opening an MRI with its atlas, every control reads
// back as the scene get_scene returns (the expectation is computed here from that document, not
// by the client's code); CT windows are offered for CT only; the atlas's region names are listed.
// The MRI part needs mricron-data (/usr/share/mricron/templates) and says so where it is absent.
// Usage: node e2e/controls.mjs [path/to/cutaway-server]
import { chromium } from "playwright-core";
import { existsSync, mkdirSync } from "node:fs";
import path from "node:path";
import { freePort, root, startServer, stopServer } from "./harness.mjs";
import { canvasInfo, difference, litPixelNearCentre, settle } from "./view.mjs";

const serverBin = process.argv[2] ?? path.join(root, "build/tools/cutaway-server");
const out = process.env.CUTAWAY_E2E_OUT ?? path.join(root, "out/e2e");
mkdirSync(out, { recursive: true });
const mricron = "/usr/share/mricron/templates";
const haveMri = existsSync(path.join(mricron, "ch2.nii.gz")) && existsSync(path.join(mricron, "aal.nii.gz"));

let failures = 0;
const check = (ok, what) => {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) failures++;
};
const near = (a, b, tol) => Math.abs(a - b) <= tol * Math.max(1, Math.abs(b));

// get_scene through the page's own connection (the page's WebSocket is the session: a second
// connection could not see its scene); the request goes out as any script's would.
const getScene = (page) => page.evaluate(async () => (await window.__cutawayRequest("get_scene")).scene);

// Every control against the scene document: the expected values from the document alone.
async function controlsMatchScene(page, when) {
  await page.waitForTimeout(700); // the client refreshes its copy of the scene 400 ms after a change
  const scene = await getScene(page);
  const tf = scene.transfer_function;
  const pts = tf.opacity;
  const win = tf.window ?? { width: pts[pts.length - 1][0] - pts[0][0], level: (pts[0][0] + pts[pts.length - 1][0]) / 2 };
  const layout = scene.layout ?? { progress: 0, distance: 0.5, view: 0, spacing: 1, return: 1 };
  const dom = await page.evaluate(() => {
    const v = (id) => document.getElementById(id).value;
    return { preset: v("preset"), ww: +v("ww"), wl: +v("wl"), progress: +v("progress"), distance: +v("k-distance"), view: +v("k-view"),
      spacing: +v("k-spacing"), ret: +v("k-return"), still: v("still-quality"), context: +v("context") };
  });
  const wrong = [];
  const expectEq = (name, got, want, tol = 0) => {
    if (tol ? !near(got, want, tol) : got !== want) wrong.push(`${name} shows ${got}, the scene has ${want}`);
  };
  expectEq("preset", dom.preset, /^(CT|MR|MIP|MinIP)/.test(tf.name) ? tf.name : "custom");
  // The fields round to the range's digits: within 0.5 % of the width.
  expectEq("window", dom.ww, win.width, 0.005);
  if (Math.abs(dom.wl - win.level) > 0.005 * win.width + 0.5) wrong.push(`level shows ${dom.wl}, the scene has ${win.level}`);
  expectEq("explode (progress)", dom.progress, layout.progress, 0.01);
  expectEq("explosion distance", dom.distance, layout.distance, 0.03);
  expectEq("viewing force", dom.view, layout.view, 0.01);
  expectEq("spacing", dom.spacing, layout.spacing, 0.01);
  expectEq("return force", dom.ret, layout.return, 0.03);
  expectEq("still quality", dom.still, scene.quality.preset);
  expectEq("context opacity", dom.context, scene.context?.opacity ?? 0, 0.03);
  check(wrong.length === 0, `${when}: every control shows the scene${wrong.length ? ` (${wrong.join("; ")})` : ""}`);
  return scene;
}


const port = await freePort();
const server = await startServer(serverBin, port, haveMri ? ["--data", mricron] : []);
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium", args: ["--no-sandbox"] });
try {
  const context = await browser.newContext({ viewport: { width: 1000, height: 700 } });
  const page = await context.newPage();
  page.on("pageerror", (e) => {
    console.log(`page error: ${e.message}`);
    failures++;
  });
  const missing = [];
  page.on("response", (r) => r.status() >= 400 && missing.push(`${r.status()} ${r.url()}`));
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForFunction(() => window.__cutaway?.framesDrawn > 0, null, { timeout: 30000 });
  await settle(page);
  const demo = await controlsMatchScene(page, "the demo scene");
  check(missing.length === 0, `a clean load asks for nothing the server lacks (${missing.join(", ") || "no 4xx"})`);
  check(demo.quality.preset === "high", `connecting keeps the demo's still quality (${demo.quality.preset})`);
  const windowPresets = () => page.evaluate(() => [...document.getElementById("window-preset").options].map((o) => o.value));

  // Window/level by right-drag: the window moves, and the fields follow.
  const box = await page.locator("#view").boundingBox();
  const before = demo.transfer_function.window;
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down({ button: "right" });
  for (let i = 1; i <= 8; ++i) await page.mouse.move(box.x + box.width / 2 + i * 10, box.y + box.height / 2 + i * 6);
  await page.mouse.up({ button: "right" });
  await settle(page);
  const dragged = await controlsMatchScene(page, "after a right-drag");
  const w = dragged.transfer_function.window;
  check(w !== null && (before === null || w.width !== before.width), `a right-drag sets the window (${JSON.stringify(before)} -> ${JSON.stringify(w)})`);
  // Typed fields apply with Enter.
  await page.locator("#ww").fill("300");
  await page.locator("#wl").fill("100");
  await page.locator("#wl").press("Enter");
  await settle(page);
  const typed = await controlsMatchScene(page, "after typing the window and Enter");
  check(typed.transfer_function.window?.width === 300 && typed.transfer_function.window?.level === 100,
    `Enter applies the typed window (${JSON.stringify(typed.transfer_function.window)})`);
  const phantomPresets = await windowPresets();
  const units = await page.evaluate(() => window.__cutaway.units);
  check(units === "HU" && ["auto", "Brain", "Soft tissue", "Abdomen", "Lung", "Bone"].every((w) => phantomPresets.includes(w)),
    `CT windows and the automatic one are offered for a CT volume (the phantom, in ${units}: ${phantomPresets.join(", ")})`);
  await page.screenshot({ path: path.join(out, "controls-1-window.png") });

  // The opacity editor: a double-click adds a point where it is (value and opacity from the
  // canvas's axes), Delete on the selected point removes it; each edit reaches the scene.
  const opacityOf = async () => (await page.evaluate(() => window.__cutawayRequest("get_scene"))).scene.transfer_function.opacity;
  const pointsBefore = await opacityOf();
  const tfBox = await page.locator("#tf-editor").boundingBox();
  const range = await page.evaluate(() => window.__cutaway.range);
  await page.mouse.dblclick(tfBox.x + 0.5 * tfBox.width, tfBox.y + 0.5 * tfBox.height);
  await settle(page);
  const pointsAdded = await opacityOf();
  const mid = (range[0] + range[1]) / 2;
  const added = pointsAdded.find((p) => !pointsBefore.some((q) => q[0] === p[0] && q[1] === p[1]));
  check(pointsAdded.length === pointsBefore.length + 1 && added && Math.abs(added[0] - mid) < 0.02 * (range[1] - range[0]) && Math.abs(added[1] - 0.5) < 0.05,
    `a double-click in the opacity editor adds a point there (${pointsBefore.length} -> ${pointsAdded.length} points, ${JSON.stringify(added)}, want [${mid.toFixed(0)}, 0.5])`);
  await page.mouse.click(tfBox.x + 0.5 * tfBox.width, tfBox.y + 0.5 * tfBox.height);
  await page.locator("#tf-editor").press("Delete");
  await settle(page);
  check((await opacityOf()).length === pointsBefore.length, "Delete removes the selected point");

  // The part tools on the demo's 8 parts: hide all, show all, isolate the selected one (chosen by
  // a double-click on its name, which the list keeps in sight).
  const visibility = async () => (await getScene(page)).parts.map((p) => p.visible);
  const toastText = () => page.evaluate(() => [document.getElementById("toast").textContent, document.getElementById("toast").title]);
  await page.locator("#parts-isolate").click();
  const [noSelection] = await toastText();
  check(/select a part first/i.test(noSelection), `isolate without a selection says what to do ("${noSelection}")`);
  await page.locator("#parts-none").click();
  await page.waitForTimeout(500);
  const none = await visibility();
  check(none.length === 8 && none.every((v) => v === false), `Hide all hides every part (${none.join(" ")})`);
  await page.locator("#parts-all").click();
  await page.waitForTimeout(500);
  const all = await visibility();
  check(all.length === 8 && all.every((v) => v === true), `Show all shows every part (${all.join(" ")})`);
  await page.locator("#part-list label").nth(5).dblclick();
  await page.waitForFunction(() => window.__cutaway.selected === 5, null, { timeout: 10000 }).catch(() => {});
  await page.locator("#parts-isolate").click();
  await page.waitForTimeout(700);
  const isolated = await visibility();
  check(isolated.every((v, i) => v === (i === 5)), `Isolate shows the selected part alone (${isolated.join(" ")})`);
  const inSight = await page.evaluate(() => {
    const list = document.getElementById("part-list").getBoundingClientRect(), sel = document.querySelector("#part-list .sel");
    if (!sel) return false;
    const r = sel.getBoundingClientRect();
    return r.top >= list.top - 1 && r.bottom <= list.bottom + 1;
  });
  check(inSight, "the selected part is highlighted in the list and in sight");
  await page.locator("#parts-all").click();
  await settle(page);
  // A change the panel did not make (a script on the same session) shows in the panel: the
  // server pushes the scene (scene events); the client does not poll.
  await page.evaluate(() => window.__cutawayRequest("layout", { layout: { progress: 0.42, spacing: 2.5 } }));
  await page.waitForFunction(() => Math.abs(+document.getElementById("progress").value - 0.42) < 0.006, null, { timeout: 10000 }).catch(() => {});
  const pushed = await page.evaluate(() => [+document.getElementById("progress").value, +document.getElementById("k-spacing").value, window.__cutaway.revision]);
  check(Math.abs(pushed[0] - 0.42) < 0.006 && Math.abs(pushed[1] - 2.5) < 0.01 && pushed[2] > 0,
    `a change made elsewhere shows in the panel, pushed by the server (explode ${pushed[0]}, spacing ${pushed[1]}, revision ${pushed[2]})`);
  await settle(page);
  await controlsMatchScene(page, "after a change made elsewhere");
  // The six standard views and the reset: the letters on the view's edges and the orientation
  // cube's front face are what each view must show (radiological convention: seen from the
  // front, the patient's left is on the screen's right).
  const letters = () => page.evaluate(() => ["left", "right", "top", "bottom"].map((e) => document.getElementById(`orient-${e}`).textContent).join(" "));
  for (const [view, want, front] of [["A", "R L S I", "A"], ["P", "L R S I", "P"], ["L", "A P S I", "L"], ["R", "P A S I", "R"]]) {
    await page.locator(`#views [data-view="${view}"]`).click();
    await page.waitForTimeout(400);
    const got = await letters(), cube = await page.evaluate(() => window.__cutaway.cubeFront);
    check(got === want && cube === front, `the ${view} view: edges ${got} (want ${want}), the cube's front face ${cube}`);
  }
  await page.locator('#views [data-view="S"]').click();
  await page.waitForTimeout(400);
  check((await page.evaluate(() => window.__cutaway.cubeFront)) === "S", "the superior view: the cube shows S");
  await page.locator("#view-reset").click();
  await page.waitForTimeout(400);
  const reset = await letters();
  check(reset.split(" ").some((l) => l.length > 1), `Reset returns to the oblique start view (${reset})`);
  // The help over a tool: Escape closes the help (not the tool), and keys do not reach the view
  // behind it; a second Escape ends the tool.
  await page.locator("#view").focus();
  await page.keyboard.press("p");
  await page.keyboard.press("?");
  const helpOpen = await page.evaluate(() => document.getElementById("help").open);
  await page.keyboard.press("m"); // behind the modal: no tool change
  await page.keyboard.press("Escape");
  const afterEsc = await page.evaluate(() => [document.getElementById("help").open, document.getElementById("plane-tool").getAttribute("aria-pressed"),
    document.getElementById("measure-tool").getAttribute("aria-pressed")]);
  await page.keyboard.press("Escape");
  const toolAfter = await page.locator("#plane-tool").getAttribute("aria-pressed");
  check(helpOpen && afterEsc.join(" ") === "false true false" && toolAfter === "false",
    `? opens the help over the plane tool, keys stay out of the view, Escape closes the help, a second ends the tool (${helpOpen} ${afterEsc.join(" ")} ${toolAfter})`);
  await settle(page);
  // A click on the view names what it met beside the pointer.
  const lit = (await litPixelNearCentre(page)) ?? [0.5, 0.5];
  await page.mouse.click(box.x + lit[0] * box.width, box.y + lit[1] * box.height);
  await page.waitForFunction(() => !document.getElementById("pick-tip").hidden, null, { timeout: 5000 }).catch(() => {});
  const tip = await page.evaluate(() => [document.getElementById("pick-tip").hidden, document.getElementById("pick-tip").textContent]);
  const names = await page.evaluate(() => window.__cutaway.parts.map((p) => p.name));
  check(!tip[0] && names.some((n) => tip[1].startsWith(n)), `a click shows the name of the part under it ("${tip[1]}")`);
  // A server's refusal in plain words, its own text on hover.
  await page.locator("#cut-labels").click(); // the phantom has no label map
  await page.waitForTimeout(700);
  const [plain, detail] = await toastText();
  check(plain.length > 0 && !plain.includes("cut.labels") && detail.includes("cut.labels"),
    `an error reads in plain words ("${plain}"), the server's text on hover ("${detail}")`);
  // ?restore=1 restores this tab's scene, not another tab's: a second tab gets the start scene.
  await page.locator("#preset").selectOption("CT-Bone");
  await settle(page);
  const other = await context.newPage();
  await other.goto(`http://127.0.0.1:${port}/?restore=1`);
  await other.waitForFunction(() => window.__cutaway?.framesDrawn > 0 && window.__cutaway.scene, null, { timeout: 30000 });
  const otherTf = await other.evaluate(() => window.__cutaway.scene.transfer_function.name);
  check(otherTf === demo.transfer_function.name, `a new tab with ?restore=1 does not take the other tab's scene (${otherTf})`);
  await other.close();

  if (!haveMri) {
    console.log("skip the MRI checks: mricron-data is not installed (apt-get install mricron-data)");
  } else {
    // The menus tell atlases from images (list_volumes' kind): mricron's MRI templates under
    // Images, its atlases under Label maps, and the Label map menu offers the atlases first.
    const groups = (id) => page.evaluate((id) => [...document.getElementById(id).querySelectorAll("optgroup")].map((g) =>
      [g.label, [...g.querySelectorAll("option")].map((o) => o.value)]), id);
    const vg = Object.fromEntries(await groups("volume")), lg = await groups("labels");
    check(vg.Images?.includes("ch2.nii.gz") && !vg.Images?.includes("aal.nii.gz") && vg["Label maps"]?.includes("aal.nii.gz") &&
      vg["Label maps"]?.includes("HarvardOxford-cort-maxprob-thr0-1mm.nii.gz") && lg[0]?.[0] === "Label maps" && !lg[0][1].includes("ch2.nii.gz"),
      `the menus group images and label maps (Images: ${vg.Images?.length}, Label maps: ${vg["Label maps"]?.length}; the label menu opens with ${lg[0]?.[0]})`);
    // An MRI with its atlas: the modality's preset and window, no CT windows, region names.
    await page.locator("#volume").selectOption("ch2.nii.gz");
    await page.locator("#labels").selectOption("aal.nii.gz");
    await page.locator("#open").click();
    await page.waitForFunction(() => window.__cutaway.scene?.volume === "ch2.nii.gz", null, { timeout: 30000 });
    await settle(page, 2000);
    const mri = await controlsMatchScene(page, "after opening ch2.nii.gz with aal.nii.gz");
    check(mri.transfer_function.name === "MR-Default", `an MRI opens with the MR preset (${mri.transfer_function.name})`);
    const range = await page.evaluate(() => window.__cutaway.range);
    // Apply with the fields as shown leaves the image as it is (it once applied 400/40, a CT
    // window, and turned the head into an opaque block).
    const shown = await canvasInfo(page);
    await page.locator("#apply-window").click();
    await settle(page, 2000);
    const applied = await canvasInfo(page);
    check(difference(shown, applied) < 0.01, `Apply with the window shown leaves the MRI as it was (difference ${difference(shown, applied).toFixed(4)})`);
    const presets = await windowPresets();
    check(presets.includes("auto") && !presets.includes("Brain") && !presets.includes("Lung"),
      `no CT window on MRI (${presets.join(", ")})`);
    await page.locator("#window-preset").selectOption("auto");
    await settle(page, 2000);
    const auto = await controlsMatchScene(page, "after the automatic window");
    const aw = auto.transfer_function.window;
    check(aw && aw.width > 0 && aw.width < range[1] - range[0] && aw.level > range[0] && aw.level < range[1],
      `the automatic window lies within the MRI's values (${JSON.stringify(aw)})`);
    // Measure across the head in the anterior view: the distance shown is that between the two
    // points the server picks at the clicks (asked again here), and it is a head's width.
    await page.keyboard.press("Escape");
    await page.locator("#view").focus();
    await page.keyboard.press("1");
    await settle(page, 2000);
    await page.locator("#measure-tool").click();
    const vb = await page.locator("#view").boundingBox();
    const at = [[0.3, 0.5], [0.7, 0.5]];
    for (const [fx, fy] of at) {
      await page.mouse.click(vb.x + fx * vb.width, vb.y + fy * vb.height);
      await page.waitForTimeout(400);
    }
    const shownMm = parseFloat(await page.locator("#measure-out").textContent());
    const picks = await page.evaluate((at) => Promise.all(at.map(([x, y]) => window.__cutawayRequest("pick", { x, y }))), at);
    const [p0, p1] = picks.map((r) => r.point);
    const expectMm = p0 && p1 ? Math.hypot(p0[0] - p1[0], p0[1] - p1[1], p0[2] - p1[2]) : NaN;
    check(Math.abs(shownMm - expectMm) < 0.06 && expectMm > 40 && expectMm < 200 && Math.abs(p0[0] - p1[0]) > 0.9 * expectMm,
      `measure: two clicks across the head in the A view read ${shownMm} mm, the picked points' distance ${expectMm.toFixed(2)} mm (left-right ${Math.abs(p0?.[0] - p1?.[0]).toFixed(1)} mm)`);
    const marks = async () => page.evaluate(() => document.getElementById("measure-marks").getAttribute("visibility"));
    check(await marks() === "visible", "measure: the two marks and their line show on the view");
    await page.screenshot({ path: path.join(out, "controls-measure.png") });
    await page.locator("#view").focus();
    await page.keyboard.press("2");
    await settle(page, 2000);
    check(await marks() === "hidden" && (await page.locator("#measure-out").textContent()).includes("mm"),
      "measure: the marks go when the camera moves, the distance stays in the panel");
    await page.keyboard.press("Escape");
    check(await page.locator("#measure-tool").getAttribute("aria-pressed") === "false", "measure: Escape ends the tool");
    await page.locator("#cut-labels").click();
    await page.waitForFunction(() => window.__cutaway.parts.length > 100, null, { timeout: 60000 }).catch(() => {});
    const names = await page.evaluate(() => window.__cutaway.parts.map((p) => p.name));
    check(names.length === 116 && names.includes("Precentral_L") && names.includes("Vermis_10"),
      `one part per AAL region, named from aal.nii.txt (${names.length} parts: ${names.slice(0, 3).join(", ")} ...)`);
    const listed = await page.locator("#part-list").textContent();
    check(listed.includes("Hippocampus_L"), "the part list shows the region names");
    await settle(page, 3000);
    await controlsMatchScene(page, "after the label cut");
    await page.screenshot({ path: path.join(out, "controls-2-atlas.png") });

    // Colour parts by label: every region its own colour (aal.nii.txt has none: the palette),
    // a swatch beside each name, the image in colour; unticked, the transfer function's again.
    const chroma = (info) => {
      let s = 0, n = 0;
      for (let i = 0; i < info.pixels.length; i += 4) {
        const [r, g, b] = [info.pixels[i], info.pixels[i + 1], info.pixels[i + 2]];
        if (r + g + b > 60) s += Math.max(r, g, b) - Math.min(r, g, b), n++;
      }
      return n ? s / n : 0;
    };
    const grey = chroma(await canvasInfo(page));
    await page.locator("#part-colors").check();
    await page.waitForFunction(() => (window.__cutaway.scene?.parts ?? []).every((p) => Array.isArray(p.color)), null, { timeout: 20000 }).catch(() => {});
    await settle(page, 3000);
    const colours = await page.evaluate(() => window.__cutaway.scene.parts.map((p) => (p.color ?? []).join(",")));
    const swatches = await page.locator("#part-list .swatch").count();
    const coloured = chroma(await canvasInfo(page));
    check(colours.length === 116 && new Set(colours).size > 50 && swatches === 116 && coloured > grey + 20,
      `Colour parts by label: ${new Set(colours).size} colours over 116 parts, ${swatches} swatches, the image's chroma ${grey.toFixed(0)} -> ${coloured.toFixed(0)}`);
    await page.screenshot({ path: path.join(out, "controls-2-atlas-coloured.png") });
    await page.locator("#part-colors").uncheck();
    await page.waitForFunction(() => (window.__cutaway.scene?.parts ?? []).every((p) => p.color === undefined), null, { timeout: 20000 }).catch(() => {});
    await settle(page, 3000);
    check(chroma(await canvasInfo(page)) < grey + 5 && !(await page.locator("#part-colors").isChecked()),
      "unticked, the parts take the transfer function's colours again");

    // The heavy scene, exploded and dragged: the server lowers the resolution below the preset's
    // 50 % to hold the panel's frame rate, the view says it is refining, and the still (100 %)
    // replaces the drafts when the drag ends.
    check(await page.locator("#target-fps").inputValue() === "15", "the panel holds 15 frames/s while moving by default");
    await page.locator("#progress").fill("1");
    await settle(page, 3000);
    // The still before the drag: over 2.5 s, the still after it is previewed; under 1.5 s, not.
    const stillMs = await page.evaluate(() => (window.__cutaway.lastHeader.renderEndUs - window.__cutaway.lastHeader.renderStartUs) / 1000);
    const box = await page.locator("#view").boundingBox();
    const cx = box.x + box.width / 2, cy = box.y + box.height / 2;
    await page.evaluate(() => {
      window.__drag = [];
      window.__dragTimer = setInterval(() => {
        const h = window.__cutaway.lastHeader;
        window.__drag.push({ still: h.still, preview: h.preview, percent: h.resolutionPercent, up: !!window.__up,
          refining: !document.getElementById("refining").hidden, status: document.getElementById("st-quality").textContent });
      }, 50);
    });
    await page.mouse.move(cx, cy);
    await page.mouse.down();
    for (let i = 1; i <= 60; ++i) {
      await page.mouse.move(cx + 120 * Math.sin(i / 10), cy + 20 * Math.cos(i / 10));
      await page.waitForTimeout(33);
    }
    await page.mouse.up();
    await page.evaluate(() => (window.__up = true));
    const drag = await page.evaluate(() => window.__drag.slice());
    const moving = drag.filter((d) => !d.still && !d.preview);
    const lowest = Math.min(...moving.map((d) => d.percent));
    check(moving.length > 0 && lowest < 50, `dragging the 116 exploded regions renders below 50 % to hold the rate (lowest ${lowest} %)`);
    check(moving.some((d) => d.refining) && moving.every((d) => d.refining), "the view says 'refining' over every draft frame");
    // The drag's last moves may still be in flight at mouse-up: their draft comes, then their still.
    await settle(page, 5000);
    const after = await page.evaluate(() => {
      clearInterval(window.__dragTimer);
      return window.__drag.filter((d) => d.up);
    });
    const previews = after.filter((d) => d.preview);
    if (stillMs > 2500)
      check(previews.length > 0 && previews.every((d) => d.percent === 100 && d.refining && d.status.startsWith("preview")),
        `a still of ${(stillMs / 1000).toFixed(1)} s is previewed at full resolution, 'refining' and 'preview' shown (${previews.length} samples)`);
    else if (stillMs < 1500) check(previews.length === 0, `a still of ${(stillMs / 1000).toFixed(1)} s has no preview`);
    else console.log(`note: the still took ${(stillMs / 1000).toFixed(1)} s, near the 2-s preview bar: ${previews.length} preview samples, not checked`);
    const stillCame = await page.evaluate(() => window.__cutaway.lastHeader.still);
    const end = await page.evaluate(() => [window.__cutaway.lastHeader.resolutionPercent, document.getElementById("refining").hidden]);
    check(stillCame && end[0] === 100 && end[1], `the still follows at full resolution and the hint goes (${end[0]} %, hint hidden: ${end[1]})`);
    await page.screenshot({ path: path.join(out, "controls-3-atlas-exploded.png") });
  }
} finally {
  await browser.close();
  await stopServer(server);
}
console.log(failures ? `controls e2e: ${failures} check(s) failed` : "controls e2e: all checks passed");
process.exit(failures ? 1 : 0);
