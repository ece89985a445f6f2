// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The panel: every control shows the scene as the server has it (the store's scene, read by
// controls.ts's controlsOfScene) and asks for changes through change(); volumes and the PACS,
// cuts, the part list, layout, window/level, quality, export, scene files, the transfer-function
// editor (tf-editor.ts).

import { FrameHeader, Json } from "./protocol.js";
import { clamp, exportSizes, filterParts, volumeMenus, VolumeListing } from "./state.js";
import { CT_WINDOWS, TF_PRESETS, Window, autoWindow, controlsOfScene, isCt, roundWindow } from "./controls.js";
import { OpacityEditor } from "./tf-editor.js";
import { api, change, refreshScene, refuseOffline } from "./connection.js";
import { canvas, onExported, onResize, sendSize } from "./frames.js";
import { app, onScene, onVolume, takeVolumeInfo, volumeInfo } from "./store.js";
import { $, download, say, showSelect, toast } from "./ui.js";

// ---- what the panel shows -----------------------------------------------------------------
// The transfer-function editor: its points are the session's opacity.
const tfEditor = new OpacityEditor($<HTMLCanvasElement>("tf-editor"), app, () => {
  const cur = app.scene?.transfer_function;
  if (!cur) return;
  void change("transfer_function", { transfer_function: { ...cur, opacity: app.opacity, window: null } });
});


onScene((scene) => {
  // A selection on its way to the server outlives scenes sent before it arrived.
  if (pendingSelect !== null) app.selected = pendingSelect;
  showSelected(app.selected);
  const c = controlsOfScene(scene);
  showSelect("preset", c.preset);
  showSelect("still-quality", c.still);
  const setRange = (id: string, v: number) => {
    if (document.activeElement !== $(id)) $<HTMLInputElement>(id).value = String(v);
  };
  setRange("progress", c.progress);
  $("progress-out").textContent = c.progress.toFixed(2);
  setRange("k-distance", c.distance);
  setRange("k-view", c.view);
  setRange("k-spacing", c.spacing);
  setRange("k-return", c.ret);
  setRange("context", c.context);
  // Checked where the parts have their own colours (`colors: "table"`, or a script's).
  $<HTMLInputElement>("part-colors").checked = Array.isArray(scene?.parts) && scene.parts.some((p: any) => Array.isArray(p?.color));
  if (!app.windowDragging) showWindow(c.window);
  renderPartList();
  // The Volume menu follows the scene's volume when that changes, not on every scene: a choice
  // the user is making there (before Open) is not taken back by a scene event.
  if (scene?.volume && scene.volume !== shownVolume) {
    const vsel = $<HTMLSelectElement>("volume");
    if ([...vsel.options].some((o) => o.value === scene.volume)) {
      vsel.value = scene.volume;
      shownVolume = scene.volume;
    }
  }
  tfEditor.draw();
});
let shownVolume = "";
onVolume(() => {
  fillWindowPresets();
  tfEditor.draw();
});

function showSelected(part: number): void {
  app.selected = part;
  $("selected").textContent = part >= 0 ? app.parts[part]?.name ?? `part ${part}` : "none";
}

// Selects a part (-1: none): the panel at once, the image (its tint, the layout's focus) when
// the server has it.
let pendingSelect: number | null = null;
export async function select(part: number): Promise<void> {
  showSelected(part);
  renderPartList();
  if (!app.parts.length) return;
  pendingSelect = part;
  try {
    await sendLayout();
  } finally {
    if (pendingSelect === part) pendingSelect = null;
  }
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
    label.append(box, " ");
    const rgb = looks[p.part]?.color;
    if (Array.isArray(rgb)) {
      const sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = `rgb(${rgb.map((v: number) => Math.round(255 * v)).join(",")})`;
      label.append(sw);
    }
    label.append(p.name);
    if (p.part === app.selected) label.classList.add("sel");
    label.addEventListener("dblclick", () => void select(p.part));
    list.append(label);
  }
  list.querySelector(".sel")?.scrollIntoView({ block: "nearest" });
}

// ---- window/level ---------------------------------------------------------------------------

export function showWindow(w: Window | null): void {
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
for (const name of TF_PRESETS) $<HTMLSelectElement>("preset").add(new Option(name, name));
$("preset").addEventListener("change", () => {
  const name = $<HTMLSelectElement>("preset").value;
  if (TF_PRESETS.includes(name)) void change("transfer_function", { transfer_function: { preset: name } });
});

// ---- volumes and the PACS -------------------------------------------------------------------

export async function listVolumes(): Promise<void> {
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
    const r = await api.request("search_pacs", q);
    if (!r.studies.length) studies.textContent = "no studies";
    for (const st of r.studies)
      listButton(studies, `${st.date || "?"} · ${st.modalities || "?"} · ${st.description || "(no description)"} · ${st.series} series`, async () => {
        series.innerHTML = "";
        try {
          const sr = await api.request("search_pacs", { level: "series", study: st.uid });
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

// ---- cuts, parts and layout -----------------------------------------------------------------

export async function applyCut(cut: any): Promise<void> {
  const r = await change("cut", { cut });
  if (r) {
    showSelected(-1);
    await sendLayout();
    await refreshScene();
  }
}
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
  await change("parts", { parts: [{ part: 0, visible: false }], context: { opacity: 0 } });
});

function sendLayout(): Promise<any> {
  const layout: Record<string, Json> = {
    progress: +$<HTMLInputElement>("progress").value,
    distance: +$<HTMLInputElement>("k-distance").value,
    view: +$<HTMLInputElement>("k-view").value,
    spacing: +$<HTMLInputElement>("k-spacing").value,
    return: +$<HTMLInputElement>("k-return").value,
  };
  if (app.selected >= 0) layout.select = { part: app.selected };
  return change("layout", { layout, animation_s: 0.3 });
}
for (const id of ["progress", "k-distance", "k-view", "k-spacing", "k-return"])
  $(id).addEventListener("input", () => {
    $("progress-out").textContent = (+$<HTMLInputElement>("progress").value).toFixed(2);
    if (!app.parts.length) return;
    void sendLayout();
  });
$("deselect").addEventListener("click", () => void select(-1));
$("part-search").addEventListener("input", renderPartList);
$("context").addEventListener("change", () => void change("parts", { context: { opacity: +$<HTMLInputElement>("context").value } }));

// Show all, hide all, isolate the selected part: one `parts` request for every part.
// False (and the user told what to do) where there are no parts yet.
function haveParts(): boolean {
  if (!app.parts.length) toast("Cut the volume first (Cut slabs, Cut box or One part per label).");
  return app.parts.length > 0;
}
function setVisibility(visible: (part: number) => boolean): void {
  if (!haveParts()) return;
  void change("parts", { parts: app.parts.map((p) => ({ part: p.part, visible: visible(p.part) })) });
}
$("part-colors").addEventListener("change", () => {
  const box = $<HTMLInputElement>("part-colors");
  if (!haveParts()) {
    box.checked = false;
    return;
  }
  void change("parts", { colors: box.checked ? "table" : "none" });
});
$("parts-all").addEventListener("click", () => setVisibility(() => true));
$("parts-none").addEventListener("click", () => setVisibility(() => false));
$("parts-isolate").addEventListener("click", () => {
  if (app.selected < 0) toast("Select a part first: click it in the view or double-click its name.");
  else setVisibility((p) => p === app.selected);
});

// ---- quality ----------------------------------------------------------------------------------

// The quality while moving: its preset, and the frame rate the server holds by lowering the
// resolution (the quality's target_fps; 0 keeps the preset's fixed scale).
export function interactiveQuality(): { preset: string; target_fps?: number } {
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
for (const id of ["quality", "still-quality", "target-fps"]) $(id).addEventListener("change", () => void applyQuality());

// ---- export and scene files -------------------------------------------------------------------

// Save image: the server renders the scene at the still quality at the chosen size (an export,
// PROTOCOL.md `render_still`), sent as one frame that is saved, never drawn.
function fillExportSizes(): void {
  const sel = $<HTMLSelectElement>("export-size");
  const keep = sel.selectedIndex;
  sel.innerHTML = "";
  for (const o of exportSizes(canvas.width, canvas.height, app.maxExportPixels)) {
    const opt = document.createElement("option");
    opt.value = `${o.width}x${o.height}`;
    opt.textContent = o.label;
    sel.append(opt);
  }
  sel.selectedIndex = Math.max(0, Math.min(keep, sel.options.length - 1));
}
onResize(fillExportSizes);
$("export").addEventListener("click", async () => {
  if (refuseOffline()) return;
  const [width, height] = $<HTMLSelectElement>("export-size").value.split("x").map(Number);
  try {
    $("export").setAttribute("aria-busy", "true");
    await api.request("render_still", { width, height, format: $<HTMLSelectElement>("export-format").value });
  } catch (e) {
    $("export").removeAttribute("aria-busy");
    say(e, "export");
  }
});
onExported((h: FrameHeader, bytes: Uint8Array) => {
  $("export").removeAttribute("aria-busy");
  const name = String(app.scene?.volume ?? "cutaway").split(/[\\/]/).pop()!.replace(/\.(nii|nrrd|mha|mhd|dcm)(\.gz)?$/i, "").replace(/[^\w.-]+/g, "_");
  download(new Blob([bytes as BlobPart], { type: h.png ? "image/png" : "image/jpeg" }), `${name || "cutaway"}-${h.width}x${h.height}.${h.png ? "png" : "jpg"}`);
});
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

// ---- the panel itself -------------------------------------------------------------------------

// The panel folds away (by default on a phone-sized window, where it then opens over the view).
function setPanel(open: boolean): void {
  $("app").classList.toggle("collapsed", !open);
  $("panel-toggle").setAttribute("aria-expanded", String(open));
}
setPanel(!window.matchMedia("(max-width: 700px)").matches);
$("panel-toggle").addEventListener("click", () => setPanel($("app").classList.contains("collapsed")));
