"use strict";
// Time-series plots shared by the live page (the last 30 s) and the review page (a whole recording).
// Drawn by hand on canvases: five plots of at most some hundred lines, no library to serve (docs/speed.md,
// "Looking back on a flight").

const PLOT_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"];

// The five plots, in the order both pages show them: a swarm-wide series or one per drone.
const PLOT_SPECS = [
  {key: "pair", title: "smallest pair distance [m]", series: ["min_pair_distance_m"]},
  {key: "clearance", title: "clearance from the nearest pole [m]", perDrone: "clearance_m"},
  {key: "speed", title: "speed [m/s]", perDrone: "speed_mps"},
  {key: "tracking", title: "setpoint to pose [m]", perDrone: "tracking_error_m"},
  {key: "latency", title: "latency at the recorder [s]: setpoints, poses",
   liveTitle: "latency at the dashboard [s]: setpoints, poses", series: ["setpoint_latency_s", "pose_latency_s"]},
];

function makePlotCanvas(parent, title) {
  const canvas = document.createElement("canvas");
  canvas.className = "plot"; canvas.dataset.title = title;
  parent.appendChild(canvas);
  return canvas;
}

// lines: [{t: [...], values: [... or null], color?}]; the x axis spans t0..t1 [s]; a red cursor at ``cursor``
// (null: none). ``note`` follows the title. Marks the canvas drawn (data-drawn="1").
function drawPlotLines(canvas, title, lines, t0, t1, cursor, note) {
  const g = canvas.getContext("2d");
  canvas.width = canvas.clientWidth || 600; canvas.height = canvas.clientHeight || 110;
  g.clearRect(0, 0, canvas.width, canvas.height);
  let lo = Infinity, hi = -Infinity;
  for (const l of lines) for (const v of l.values) if (v !== null) { if (v < lo) lo = v; if (v > hi) hi = v; }
  g.fillStyle = "#333";
  if (lo === Infinity) { g.fillText(title + ": nothing yet", 6, 14); canvas.dataset.drawn = "1"; return; }
  if (hi - lo < 1e-9) { hi += 0.5; lo -= 0.5; }
  const pad = 4, top = 16, span = Math.max(t1 - t0, 1e-9);
  const x = (t) => pad + (t - t0) / span * (canvas.width - 2 * pad);
  const y = (v) => canvas.height - pad - (v - lo) / (hi - lo) * (canvas.height - top - pad);
  lines.forEach((l, i) => {
    g.strokeStyle = l.color || PLOT_COLORS[i % PLOT_COLORS.length]; g.beginPath();
    let moved = false;
    for (let j = 0; j < l.t.length; j++) {
      const v = l.values[j];
      if (v === null) { moved = false; continue; }
      if (moved) g.lineTo(x(l.t[j]), y(v)); else { g.moveTo(x(l.t[j]), y(v)); moved = true; }
    }
    g.stroke();
  });
  g.fillStyle = "#333";
  g.fillText(`${title}   ${lo.toFixed(3)} .. ${hi.toFixed(3)}${note ? "   " + note : ""}`, 6, 12);
  if (cursor !== null) {
    g.strokeStyle = "#d23b3b"; g.beginPath(); g.moveTo(x(cursor), top); g.lineTo(x(cursor), canvas.height); g.stroke();
  }
  canvas.dataset.drawn = "1";
}

// A series over a sliding window, kept as buckets of ``bucketS`` [s] that each hold the smallest and the
// largest value seen in them: drawn min then max, so the window's extremes are on the plot.
class WindowSeries {
  constructor(windowS, bucketS) { this.windowS = windowS; this.bucketS = bucketS; this.buckets = []; }

  add(t, v, label) {
    if (!Number.isFinite(v)) return;
    const start = Math.floor(t / this.bucketS) * this.bucketS, last = this.buckets[this.buckets.length - 1];
    if (last && last.t === start) {
      if (v < last.min) { last.min = v; last.label = label; }
      if (v > last.max) last.max = v;
    } else if (!last || start > last.t) {
      this.buckets.push({t: start, min: v, max: v, label});
    }
    while (this.buckets.length && this.buckets[0].t < t - this.windowS) this.buckets.shift();
  }

  line(color) {
    const t = [], values = [];
    for (const b of this.buckets) { t.push(b.t, b.t + this.bucketS / 2); values.push(b.min, b.max); }
    return {t, values, color};
  }

  lowest() {  // the bucket with the window's smallest value, or null
    let best = null;
    for (const b of this.buckets) if (!best || b.min < best.min) best = b;
    return best;
  }

  latest() { const b = this.buckets[this.buckets.length - 1]; return b ? b.min : null; }
}
