/* The mesh map: a run's macro mesh (reference configuration) with each cell split among its Gauss
   points (every pixel of a cell takes the colour of its nearest Gauss point), coloured by one
   Gauss-point field, with the element outlines, the Gauss points and a colour bar. No dependencies. */
"use strict";

const MeshMap = (() => {
  // viridis, 9 stops (matplotlib's table sampled at 0, 1/8, ..., 1)
  const VIRIDIS = [[68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]];

  function colour(u) {
    if (!Number.isFinite(u)) return [190, 190, 190];
    const x = Math.min(Math.max(u, 0), 1) * (VIRIDIS.length - 1);
    const i = Math.min(Math.floor(x), VIRIDIS.length - 2), f = x - i;
    const a = VIRIDIS[i], b = VIRIDIS[i + 1];
    return [0, 1, 2].map(k => Math.round(a[k] + f * (b[k] - a[k])));
  }

  /** Shear strain of a deformation gradient F = [[Fxx, Fxy], [Fyx, Fyy]]: the difference of the
      principal Green–Lagrange strains, γ = E₁ − E₂ = √((Exx − Eyy)² + 4 Exy²) with E = (FᵀF − I)/2
      (the largest engineering shear strain of E; 0 for a rigid rotation or an isotropic stretch). */
  function shearStrain(F) {
    const [[a, b], [c, d]] = F;
    const C00 = a * a + c * c, C11 = b * b + d * d, C01 = a * b + c * d;
    return 0.5 * Math.sqrt((C00 - C11) ** 2 + 4 * C01 * C01);
  }

  const det = F => F[0][0] * F[1][1] - F[0][1] * F[1][0];

  /** The fields a step's answer can be drawn as: derived ones first, then every scalar field. */
  const DERIVED = {
    shear_strain: { label: "shear strain γ = E₁ − E₂ (Green–Lagrange)", needs: "F", of: shearStrain },
    volumetric_strain: { label: "volumetric strain 1 − det F (contraction > 0)", needs: "F", of: F => 1 - det(F) },
    mean_stress: { label: "mean stress −(σxx + σyy)/2 (Pa, compression > 0)", needs: "sigma", of: s => -(s[0][0] + s[1][1]) / 2 },
    sigma_xx: { label: "σxx (Pa, tension > 0)", needs: "sigma", of: s => s[0][0] },
    sigma_yy: { label: "σyy (Pa, tension > 0)", needs: "sigma", of: s => s[1][1] },
    sigma_xy: { label: "σxy (Pa)", needs: "sigma", of: s => s[0][1] },
  };
  const LABELS = {
    acoustic_indicator: "acoustic tensor: min det Q / its reference value (≤ 0: ellipticity lost)",
    acoustic_angle_deg: "acoustic tensor: angle of min det Q (°)",
    micro_coordination: "coordination number (rattlers removed)",
    micro_coordination_all: "coordination number 2 Nc / Np (all discs)",
    micro_solid_fraction: "solid fraction",
    micro_fabric_anisotropy: "fabric anisotropy a",
    micro_sliding_fraction: "sliding contacts / contacts",
    micro_broken_bonds: "broken bonds",
    micro_n_contacts: "contacts", micro_n_rattlers: "rattlers",
  };
  const PREFERRED = ["acoustic_indicator", "shear_strain", "micro_coordination"];

  function choices(fields) {
    const out = [];
    for (const [name, d] of Object.entries(DERIVED)) if (Array.isArray(fields[d.needs])) out.push({ name, label: d.label });
    for (const [name, v] of Object.entries(fields)) {
      if (Array.isArray(v) && v.length && (typeof v[0] === "number" || v[0] === null)) out.push({ name, label: LABELS[name] || name });
    }
    out.sort((p, q) => {
      const i = PREFERRED.indexOf(p.name), j = PREFERRED.indexOf(q.name);
      return (i < 0 ? 99 : i) - (j < 0 ? 99 : j);
    });
    return out;
  }

  /** The values (n_gp,) of field ``name`` in a step's ``fields`` map, or null. */
  function values(fields, name) {
    const d = DERIVED[name];
    if (d) return Array.isArray(fields[d.needs]) ? fields[d.needs].map(t => (t ? d.of(t) : NaN)) : null;
    const v = fields[name];
    return Array.isArray(v) ? v.map(x => (typeof x === "number" ? x : NaN)) : null;
  }

  /** A cell's outline, node indices in order: corners, each followed by its edge's midside node. */
  function outline(cell) {
    const n = cell.length, corners = n === 8 || n === 4 ? 4 : 3;
    if (n !== 2 * corners) return cell.slice(0, corners);
    const out = [];
    for (let k = 0; k < corners; k++) out.push(cell[k], cell[corners + k]);
    return out;
  }

  function inside(px, py, poly) {
    let hit = false;
    for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
      const [xi, yi] = poly[i], [xj, yj] = poly[j];
      if ((yi > py) !== (yj > py) && px < ((xj - xi) * (py - yi)) / (yj - yi) + xi) hit = !hit;
    }
    return hit;
  }

  function fmt(v) {
    if (!Number.isFinite(v)) return "–";
    const a = Math.abs(v);
    return a !== 0 && (a >= 1e4 || a < 1e-2) ? v.toExponential(2) : String(Number(v.toPrecision(4)));
  }

  function message(canvas, text) {
    const ctx = prepare(canvas);
    ctx.fillStyle = "#6b7385"; ctx.font = "13px system-ui, sans-serif"; ctx.textAlign = "center";
    ctx.fillText(text, canvas.clientWidth / 2, canvas.clientHeight / 2);
  }

  function prepare(canvas) {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth || canvas.width, h = canvas.clientHeight || canvas.height;
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, w, h);
    return ctx;
  }

  /** Draw ``vals`` (n_gp,) on ``mesh`` ({nodes, cells, gauss_points}); returns the values' finite
      {min, max} (NaN when none is finite). */
  function draw(canvas, mesh, vals, label) {
    const ctx = prepare(canvas);
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.width / dpr, h = canvas.height / dpr;
    const m = { l: 12, r: 96, t: 12, b: 12 };
    const xs = mesh.nodes.map(p => p[0]), ys = mesh.nodes.map(p => p[1]);
    const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
    const s = Math.min((w - m.l - m.r) / (x1 - x0 || 1), (h - m.t - m.b) / (y1 - y0 || 1));
    const ox = m.l + ((w - m.l - m.r) - s * (x1 - x0)) / 2, oy = m.t + ((h - m.t - m.b) - s * (y1 - y0)) / 2;
    const P = ([x, y]) => [ox + (x - x0) * s, oy + (y1 - y) * s];  // css px, y up
    const finite = vals.filter(Number.isFinite);
    const vmin = finite.length ? Math.min(...finite) : NaN, vmax = finite.length ? Math.max(...finite) : NaN;
    let lo = finite.length ? vmin : 0, hi = finite.length ? vmax : 1;
    if (!(hi > lo)) { const d = Math.abs(lo) * 1e-6 || 1e-12; lo -= d; hi += d; }  // a uniform field: mid-scale
    const gp = mesh.gauss_points.map(P);
    const nCell = mesh.cells.length, perCell = gp.length % nCell === 0 ? gp.length / nCell : 0;

    // every pixel of a cell takes its nearest Gauss point's colour (the cell's own points)
    const img = ctx.getImageData(0, 0, canvas.width, canvas.height), data = img.data, W = canvas.width;
    const rgb = vals.map(v => colour((v - lo) / (hi - lo)));
    mesh.cells.forEach((cell, c) => {
      const poly = outline(cell).map(k => P(mesh.nodes[k]).map(v => v * dpr));
      const own = perCell ? Array.from({ length: perCell }, (_, i) => c * perCell + i) : gp.map((_, i) => i);
      const bx0 = Math.max(0, Math.floor(Math.min(...poly.map(p => p[0])))), bx1 = Math.min(W - 1, Math.ceil(Math.max(...poly.map(p => p[0]))));
      const by0 = Math.max(0, Math.floor(Math.min(...poly.map(p => p[1])))), by1 = Math.min(canvas.height - 1, Math.ceil(Math.max(...poly.map(p => p[1]))));
      for (let py = by0; py <= by1; py++) {
        for (let px = bx0; px <= bx1; px++) {
          const cx = px + 0.5, cy = py + 0.5;
          if (!inside(cx, cy, poly)) continue;
          let best = own[0], bd = Infinity;
          for (const g of own) {
            const dx = gp[g][0] * dpr - cx, dy = gp[g][1] * dpr - cy, d2 = dx * dx + dy * dy;
            if (d2 < bd) { bd = d2; best = g; }
          }
          const o = 4 * (py * W + px), col = rgb[best];
          data[o] = col[0]; data[o + 1] = col[1]; data[o + 2] = col[2]; data[o + 3] = 255;
        }
      }
    });
    ctx.putImageData(img, 0, 0);

    ctx.strokeStyle = "#1d2330"; ctx.lineWidth = 1;
    for (const cell of mesh.cells) {
      const poly = outline(cell).map(k => P(mesh.nodes[k]));
      ctx.beginPath(); poly.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y))); ctx.closePath(); ctx.stroke();
    }
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    for (const [x, y] of gp) { ctx.beginPath(); ctx.arc(x, y, 1.6, 0, 2 * Math.PI); ctx.fill(); }

    // colour bar
    const bx = w - m.r + 18, bw = 14, by = m.t + 16, bh = h - m.t - m.b - 32;
    for (let i = 0; i < bh; i++) {
      const [r, g, b] = colour(1 - i / (bh - 1));
      ctx.fillStyle = `rgb(${r},${g},${b})`; ctx.fillRect(bx, by + i, bw, 1.5);
    }
    ctx.strokeStyle = "#1d2330"; ctx.strokeRect(bx, by, bw, bh);
    ctx.fillStyle = "#1d2330"; ctx.font = "11px system-ui, sans-serif"; ctx.textAlign = "left"; ctx.textBaseline = "middle";
    ctx.fillText(fmt(hi), bx + bw + 4, by); ctx.fillText(fmt((lo + hi) / 2), bx + bw + 4, by + bh / 2); ctx.fillText(fmt(lo), bx + bw + 4, by + bh);
    if (label) { ctx.textAlign = "center"; ctx.textBaseline = "top"; ctx.fillText(label, bx + bw / 2, 2); }
    return { min: vmin, max: vmax };
  }

  return { draw, message, values, choices, shearStrain, outline, colour };
})();
