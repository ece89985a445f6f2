// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The transfer function's opacity editor: its points over the volume's histogram on a canvas.
// Drag a point, double-click to add one, select one and press Delete to remove it; every edit
// goes to `send` (the client sends the transfer function with these points).

import { OpacityPoints, addPoint, clamp, histogramBars, movePoint, removePoint } from "./state.js";

// What the editor reads and edits: the value range, the histogram and the opacity points.
export interface OpacityModel {
  range: [number, number];
  histogram: null | { bins: number[] };
  opacity: OpacityPoints;
}

export class OpacityEditor {
  private readonly ctx: CanvasRenderingContext2D;
  private dragPoint = -1;
  private selectedPoint = -1;

  constructor(private readonly canvas: HTMLCanvasElement, private readonly model: OpacityModel, private readonly send: () => void) {
    this.ctx = canvas.getContext("2d")!;
    canvas.addEventListener("pointerdown", (e) => {
      const [x, y] = this.at(e);
      this.dragPoint = this.selectedPoint = this.nearest(x, y);
      if (this.dragPoint >= 0) canvas.setPointerCapture(e.pointerId);
      this.draw();
    });
    canvas.addEventListener("pointermove", (e) => {
      if (this.dragPoint < 0) return;
      const [v, a] = this.value(...this.at(e));
      this.model.opacity = movePoint(this.model.opacity, this.dragPoint, v, a, this.model.range[0], this.model.range[1]);
      this.draw();
    });
    canvas.addEventListener("pointerup", () => {
      if (this.dragPoint >= 0) this.send();
      this.dragPoint = -1;
    });
    canvas.addEventListener("dblclick", (e) => {
      const [v, a] = this.value(...this.at(e));
      this.model.opacity = addPoint(this.model.opacity, v, a);
      this.draw();
      this.send();
    });
    canvas.addEventListener("keydown", (e) => {
      if ((e.key === "Delete" || e.key === "Backspace") && this.selectedPoint >= 0) {
        this.model.opacity = removePoint(this.model.opacity, this.selectedPoint);
        this.selectedPoint = -1;
        this.draw();
        this.send();
        e.preventDefault();
      }
    });
  }

  draw(): void {
    const { ctx, canvas: tf, model } = this;
    ctx.clearRect(0, 0, tf.width, tf.height);
    if (model.histogram) {
      const bars = histogramBars(model.histogram.bins);
      const w = tf.width / bars.length;
      ctx.fillStyle = "#34404e";
      bars.forEach((b, i) => ctx.fillRect(i * w, tf.height - b * tf.height, Math.ceil(w), b * tf.height));
    }
    if (!model.opacity.length) return;
    ctx.strokeStyle = "#ffd35f";
    ctx.beginPath();
    model.opacity.forEach((p, i) => {
      const [x, y] = this.xy(p);
      if (i === 0) ctx.moveTo(x, y);
      else ctx.lineTo(x, y);
    });
    ctx.stroke();
    model.opacity.forEach((p, i) => {
      const [x, y] = this.xy(p);
      ctx.fillStyle = i === this.selectedPoint ? "#ffffff" : "#ffd35f";
      ctx.fillRect(x - 3, y - 3, 6, 6);
    });
  }

  // A point (value, opacity) on the canvas, and back.
  private xy(p: [number, number]): [number, number] {
    const [lo, hi] = this.model.range;
    return [((p[0] - lo) / Math.max(1e-12, hi - lo)) * this.canvas.width, (1 - p[1]) * (this.canvas.height - 8) + 4];
  }
  private value(x: number, y: number): [number, number] {
    const [lo, hi] = this.model.range;
    return [lo + (x / this.canvas.width) * (hi - lo), clamp(1 - (y - 4) / (this.canvas.height - 8), 0, 1)];
  }
  private at(e: MouseEvent): [number, number] {
    const r = this.canvas.getBoundingClientRect();
    return [((e.clientX - r.left) / r.width) * this.canvas.width, ((e.clientY - r.top) / r.height) * this.canvas.height];
  }
  private nearest(x: number, y: number): number {
    let best = -1, bd = 10;
    this.model.opacity.forEach((p, i) => {
      const [px, py] = this.xy(p);
      const d = Math.hypot(px - x, py - y);
      if (d < bd) (bd = d), (best = i);
    });
    return best;
  }
}
