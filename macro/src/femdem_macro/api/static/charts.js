/* The dashboard's charts, on the vendored Chart.js (static/vendor/chart.min.js, see its README):
   stress–strain, volumetric strain, Newton iterations per step, residual decay. */
"use strict";

const Charts = (() => {
  const BLUE = "#2f6fde", ORANGE = "#d9822b";
  Chart.defaults.font.family = "system-ui, -apple-system, 'Segoe UI', sans-serif";
  Chart.defaults.font.size = 11;
  Chart.defaults.color = "#6b7385";

  const axis = (title, extra = {}) => ({ type: "linear", title: { display: true, text: title }, ...extra });

  function base(type, xTitle, yTitle, extra = {}) {
    return {
      type,
      data: { datasets: [] },
      options: {
        animation: false, responsive: true, maintainAspectRatio: false, parsing: type === "bar",
        plugins: { legend: { display: false }, tooltip: { enabled: true } },
        scales: { x: axis(xTitle, extra.x), y: axis(yTitle, extra.y) },
      },
    };
  }

  function line(canvas, xTitle, yTitle, color) {
    const cfg = base("line", xTitle, yTitle, { x: { suggestedMin: 0 }, y: { suggestedMin: 0 } });
    cfg.data.datasets = [{ data: [], borderColor: color, backgroundColor: color, borderWidth: 2, pointRadius: 2.5 }];
    return new Chart(canvas, cfg);
  }

  /** Every chart, made once; the ``update*`` functions replace their data. */
  function create() {
    const iterations = new Chart($("#iter-canvas"), {
      type: "bar",
      data: { labels: [], datasets: [{ data: [], backgroundColor: BLUE }] },
      options: {
        animation: false, responsive: true, maintainAspectRatio: false,
        plugins: { legend: { display: false } },
        scales: { x: { title: { display: true, text: "step" } }, y: { beginAtZero: true, title: { display: true, text: "Newton iterations" }, ticks: { precision: 0 } } },
      },
    });
    const residuals = new Chart($("#resid-canvas"), base("line", "Newton iteration", "‖R‖ (N/m)", { x: { ticks: { precision: 0 } }, y: { type: "logarithmic" } }));
    residuals.options.plugins.legend = { display: true, position: "right", labels: { boxWidth: 10 } };
    return {
      stress: line($("#plot-canvas"), "axial strain εₐ (%)", "deviatoric stress q (Pa)", BLUE),
      volumetric: line($("#vol-canvas"), "axial strain εₐ (%)", "εᵥ = 1 − det F̄ (%)", ORANGE),
      iterations, residuals,
    };
  }

  function updateCurves(charts, points) {
    const valid = points.filter(p => p.axial_strain != null);
    const q = valid.filter(p => p.deviatoric_stress != null);
    const qMax = Math.max(0, ...q.map(p => Math.abs(p.deviatoric_stress)));
    const [scale, unit] = qMax >= 1e6 ? [1e6, "MPa"] : qMax >= 1e3 ? [1e3, "kPa"] : [1, "Pa"];
    charts.stress.data.datasets[0].data = q.map(p => ({ x: 100 * p.axial_strain, y: p.deviatoric_stress / scale }));
    charts.stress.options.scales.y.title.text = `deviatoric stress q = σ₁ − σ₃ (${unit})`;
    charts.stress.update("none");
    charts.volumetric.data.datasets[0].data = valid.filter(p => p.volumetric_strain != null)
      .map(p => ({ x: 100 * p.axial_strain, y: 100 * p.volumetric_strain }));
    charts.volumetric.update("none");
    const it = points.filter(p => p.newton_iterations != null);
    charts.iterations.data.labels = it.map(p => String(p.step));
    charts.iterations.data.datasets[0].data = it.map(p => p.newton_iterations);
    charts.iterations.update("none");
  }

  /** Residual (or correction) norms per iteration of the last ``keep`` steps: the newest darkest. */
  function updateResiduals(charts, steps, key = "residuals", keep = 10) {
    const shown = steps.filter(s => (s[key] || []).some(v => v > 0)).slice(-keep);
    charts.residuals.data.datasets = shown.map((s, i) => {
      const a = 0.25 + 0.75 * (i + 1) / shown.length;
      const color = `rgba(47, 111, 222, ${a.toFixed(2)})`;
      return {
        label: `step ${s.step}`, borderColor: color, backgroundColor: color, borderWidth: i === shown.length - 1 ? 2.5 : 1.2,
        pointRadius: 2, data: s[key].map((v, k) => ({ x: k + 1, y: v > 0 ? v : null })),
      };
    });
    charts.residuals.options.scales.y.title.text = key === "residuals" ? "‖R‖, out-of-balance forces (N/m)" : "‖δu‖, correction (m)";
    charts.residuals.update("none");
    return shown.length;
  }

  return { create, updateCurves, updateResiduals };
})();
