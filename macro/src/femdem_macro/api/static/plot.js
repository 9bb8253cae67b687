/* A small line plot on a <canvas>: linear axes with "nice" ticks, HiDPI aware, no dependencies. */
"use strict";

const LinePlot = (() => {
  function niceStep(span, count) {
    const raw = span / Math.max(count, 1);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const norm = raw / mag;
    return (norm < 1.5 ? 1 : norm < 3 ? 2 : norm < 7 ? 5 : 10) * mag;
  }

  function ticks(lo, hi, count) {
    if (!(hi > lo)) { hi = lo + 1; }
    const step = niceStep(hi - lo, count);
    const start = Math.floor(lo / step) * step, end = Math.ceil(hi / step) * step;
    const out = [];
    for (let v = start; v <= end + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    return out;
  }

  function fmt(v) {
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e4 || a < 1e-2)) return v.toExponential(1);
    return String(Number(v.toPrecision(4)));
  }

  /** Draw points [[x, y], ...] on canvas with axis labels; returns nothing. */
  function draw(canvas, points, { xLabel = "x", yLabel = "y", color = "#2f6fde" } = {}) {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth || canvas.width, h = canvas.clientHeight || canvas.height;
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, w, h);
    const m = { l: 70, r: 28, t: 12, b: 44 };
    const pw = w - m.l - m.r, ph = h - m.t - m.b;
    const xs = points.map(p => p[0]), ys = points.map(p => p[1]);
    const range = vs => {
      const lo = Math.min(0, ...vs), hi = vs.length ? Math.max(...vs) : 1;
      return hi > lo ? [lo, hi] : [lo, lo + 1];
    };
    const xt = ticks(...range(xs), 6), yt = ticks(...range(ys), 5);
    const x0 = xt[0], x1 = xt[xt.length - 1], y0 = yt[0], y1 = yt[yt.length - 1];
    const px = x => m.l + (x - x0) / (x1 - x0) * pw, py = y => m.t + ph - (y - y0) / (y1 - y0) * ph;

    ctx.font = "12px system-ui, sans-serif"; ctx.strokeStyle = "#e3e6ec"; ctx.fillStyle = "#6b7385"; ctx.lineWidth = 1;
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (const v of xt) { ctx.beginPath(); ctx.moveTo(px(v), m.t); ctx.lineTo(px(v), m.t + ph); ctx.stroke(); ctx.fillText(fmt(v), px(v), m.t + ph + 6); }
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (const v of yt) { ctx.beginPath(); ctx.moveTo(m.l, py(v)); ctx.lineTo(m.l + pw, py(v)); ctx.stroke(); ctx.fillText(fmt(v), m.l - 6, py(v)); }
    ctx.strokeStyle = "#1d2330"; ctx.strokeRect(m.l, m.t, pw, ph);
    ctx.fillStyle = "#1d2330"; ctx.textAlign = "center"; ctx.textBaseline = "bottom";
    ctx.fillText(xLabel, m.l + pw / 2, h - 4);
    ctx.save(); ctx.translate(14, m.t + ph / 2); ctx.rotate(-Math.PI / 2); ctx.textBaseline = "middle"; ctx.fillText(yLabel, 0, 0); ctx.restore();

    if (!points.length) {
      ctx.fillStyle = "#6b7385"; ctx.textBaseline = "middle"; ctx.fillText("no converged steps yet", m.l + pw / 2, m.t + ph / 2);
      return;
    }
    ctx.strokeStyle = color; ctx.lineWidth = 2; ctx.beginPath();
    points.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y))));
    ctx.stroke();
    ctx.fillStyle = color;
    for (const [x, y] of points) { ctx.beginPath(); ctx.arc(px(x), py(y), 2.5, 0, 2 * Math.PI); ctx.fill(); }
  }

  return { draw, ticks };
})();
