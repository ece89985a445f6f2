// SPDX-License-Identifier: Apache-2.0
// What the browser tests read of the view: a 160-pixel-wide copy of the canvas, the fraction of
// it lit, a hash, and its pixels.

export async function canvasInfo(page) {
  return page.evaluate(() => {
    const c = document.getElementById("view");
    const t = document.createElement("canvas");
    t.width = 160;
    t.height = Math.round((160 * c.height) / c.width);
    const g = t.getContext("2d");
    g.drawImage(c, 0, 0, t.width, t.height);
    const d = g.getImageData(0, 0, t.width, t.height).data;
    let lit = 0, hash = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (d[i] + d[i + 1] + d[i + 2] > 60) lit++;
      hash = (hash * 31 + (d[i] >> 3) + (d[i + 1] >> 3) * 7 + (d[i + 2] >> 3) * 13) >>> 0;
    }
    return { lit: lit / (d.length / 4), hash, pixels: Array.from(d) };
  });
}

// The mean difference of two canvasInfo results' red and green, in [0, 1].
export function difference(a, b) {
  let s = 0;
  for (let i = 0; i < a.pixels.length; i += 4) s += Math.abs(a.pixels[i] - b.pixels[i]) + Math.abs(a.pixels[i + 1] - b.pixels[i + 1]);
  return s / (a.pixels.length / 4) / 510;
}

// The lit pixel nearest the view's centre, as fractions of the view (null where none is lit).
export async function litPixelNearCentre(page) {
  return page.evaluate(() => {
    const c = document.getElementById("view");
    const g = document.createElement("canvas");
    g.width = c.width;
    g.height = c.height;
    const x = g.getContext("2d");
    x.drawImage(c, 0, 0);
    const d = x.getImageData(0, 0, g.width, g.height).data;
    let best = null, bd = 1e18;
    for (let y = 0; y < g.height; y += 4)
      for (let xx = 0; xx < g.width; xx += 4) {
        const i = (y * g.width + xx) * 4;
        if (d[i] + d[i + 1] + d[i + 2] < 200) continue;
        const dd = (xx - g.width / 2) ** 2 + (y - g.height / 2) ** 2;
        if (dd < bd) (bd = dd), (best = [xx / g.width, y / g.height]);
      }
    return best;
  });
}

// Until the still frame after the last change has been drawn (or four times ms have passed).
export async function settle(page, ms = 1500) {
  const start = Date.now();
  let n = await page.evaluate(() => window.__cutaway.framesDrawn);
  await page.waitForTimeout(300);
  while (Date.now() - start < ms * 4) {
    await page.waitForTimeout(ms / 3);
    const m = await page.evaluate(() => window.__cutaway.framesDrawn);
    const still = await page.evaluate(() => window.__cutaway.lastHeader?.still);
    if (m === n && still) return;
    n = m;
  }
}
