/* femdem dashboard: runs, live stress–strain curve (SSE), workers and throughput, submit and cancel. */
"use strict";

const $ = sel => document.querySelector(sel);
const TERMINAL = new Set(["completed", "stopped", "failed", "cancelled"]);
const state = { runs: [], selected: null, source: null, points: [], lastEventId: 0 };

function authHeaders(extra = {}) {
  const token = $("#token").value.trim();
  return token ? { ...extra, Authorization: `Bearer ${token}` } : extra;
}

function fmtNum(v, digits = 3) {
  return v === null || v === undefined ? "–" : Number(v).toPrecision(digits);
}

/* ---- runs table ---------------------------------------------------------------------------- */

function runRow(run) {
  const tr = document.createElement("tr");
  tr.dataset.runId = run.id;
  tr.dataset.state = run.state;
  if (run.id === state.selected) tr.classList.add("selected");
  const pct = Math.round(100 * (run.progress || 0));
  tr.innerHTML = `
    <td><span class="run-name"></span><span class="run-id">${run.id}</span></td>
    <td><span class="state ${run.state}">${run.state}</span><span class="run-reason"></span></td>
    <td><span class="bar"><span style="width:${pct}%"></span></span> <span class="pct">${pct}%</span></td>
    <td>${run.step ?? "–"}</td><td>${fmtNum(run.load_factor)}</td><td>${run.newton_iterations ?? "–"}</td>
    <td class="actions"></td>`;
  tr.querySelector(".run-name").textContent = run.name || "(unnamed)";
  // why a run stopped early or failed is shown in the row itself, not only in a tooltip
  const reason = run.state === "stopped" ? run.stop_reason : run.error;
  if (reason) {
    tr.querySelector(".run-reason").textContent = reason;
    tr.title = reason;
  }
  const actions = tr.querySelector(".actions");
  if (run.state === "queued" || run.state === "running" || run.state === "interrupted") {
    actions.append(actionButton("Cancel", "cancel", run.id));
  }
  if (run.state === "interrupted") actions.append(actionButton("Resume", "resume", run.id));
  tr.addEventListener("click", () => selectRun(run.id));
  return tr;
}

function actionButton(label, action, runId) {
  const b = document.createElement("button");
  b.className = `secondary ${action}`;
  b.textContent = label;
  b.addEventListener("click", async ev => {
    ev.stopPropagation();
    b.disabled = true;
    const r = await fetch(`/v1/runs/${runId}/${action}`, { method: "POST", headers: authHeaders() });
    if (!r.ok) $("#submit-status").textContent = `${label} failed: ${r.status} ${(await r.json()).detail ?? ""}`;
    refreshRuns();
  });
  return b;
}

async function refreshRuns() {
  try {
    const r = await fetch("/v1/runs?limit=50");
    state.runs = (await r.json()).data;
  } catch (e) { return; }
  const body = $("#runs tbody");
  body.replaceChildren(...state.runs.map(runRow));
  $("#runs-empty").hidden = state.runs.length > 0;
  if (!state.selected && state.runs.length) selectRun(state.runs[0].id);
  const sel = state.runs.find(r => r.id === state.selected);
  if (sel) $("#plot-cost").textContent = costText(sel.cost);
}

function costText(cost) {
  if (!cost) return "";
  return `DEM ${cost.dem_s.toFixed(2)} s · transport ${cost.transport_s.toFixed(2)} s · store ${cost.store_s.toFixed(2)} s · FE ${cost.fe_s.toFixed(2)} s · idle ${cost.idle_s.toFixed(2)} s`;
}

/* ---- live curve -------------------------------------------------------------------------- */

function redraw() {
  const valid = state.points.filter(p => p.axial_strain != null && p.deviatoric_stress != null);
  const qMax = Math.max(0, ...valid.map(p => Math.abs(p.deviatoric_stress)));
  const [scale, unit] = qMax >= 1e6 ? [1e6, "MPa"] : qMax >= 1e3 ? [1e3, "kPa"] : [1, "Pa"];
  const pts = valid.map(p => [100 * p.axial_strain, p.deviatoric_stress / scale]);
  LinePlot.draw($("#plot-canvas"), pts, { xLabel: "axial strain εₐ (%)", yLabel: `deviatoric stress q (${unit})` });
  $("#plot").dataset.points = String(state.points.length);
  $("#plot-count").textContent = String(state.points.length);
}

function addStep(step) {
  while (state.points.length && state.points[state.points.length - 1].step >= step.step) state.points.pop();
  state.points.push(step);
}

function selectRun(runId) {
  if (state.selected === runId && state.source) return;
  if (state.source) state.source.close();
  state.selected = runId;
  state.points = [];
  $("#plot").dataset.streamState = "";
  redraw();
  const run = state.runs.find(r => r.id === runId);
  $("#plot-title").textContent = run ? `— ${run.name || ""} ${runId}` : runId;
  document.querySelectorAll("#runs tbody tr").forEach(tr => tr.classList.toggle("selected", tr.dataset.runId === runId));
  const source = new EventSource(`/v1/runs/${runId}/events`);
  state.source = source;
  source.addEventListener("step", ev => { addStep(JSON.parse(ev.data)); redraw(); });
  source.addEventListener("state", ev => {
    const s = JSON.parse(ev.data).state;
    $("#plot").dataset.streamState = s;
    if (TERMINAL.has(s)) { source.close(); if (state.source === source) state.source = null; }
    refreshRuns();
  });
}

/* ---- stats ------------------------------------------------------------------------------- */

async function refreshStats() {
  try {
    const s = await (await fetch("/v1/stats")).json();
    $("#stat-workers").textContent = String(s.workers);
    $("#stat-jobs-rate").textContent = s.jobs_per_s == null ? "–" : s.jobs_per_s.toFixed(1);
    $("#stat-jobs-total").textContent = s.jobs_total == null ? "–" : String(Math.round(s.jobs_total));
    $("#stat-queue").textContent = s.queue_depth == null ? "–" : String(Math.round(s.queue_depth));
    $("#stat-runs").textContent = `${s.runs_by_state.running} / ${s.runs_by_state.queued}`;
  } catch (e) { /* the next poll will try again */ }
}

/* ---- submit ------------------------------------------------------------------------------ */

async function loadExamples() {
  const examples = (await (await fetch("/v1/scenes/examples")).json()).data;
  const select = $("#scene-example");
  for (const ex of examples) {
    const o = document.createElement("option");
    o.value = ex.name; o.textContent = `${ex.name} (${ex.kind ?? "?"})`;
    select.append(o);
  }
  select.addEventListener("change", () => {
    const ex = examples.find(e => e.name === select.value);
    if (ex) $("#scene-text").value = ex.toml;
  });
}

async function submitScene(ev) {
  ev.preventDefault();
  const text = $("#scene-text").value;
  const isJson = text.trim().startsWith("{");
  const errors = $("#submit-errors");
  errors.replaceChildren();
  $("#submit-status").textContent = "Submitting…";
  const r = await fetch("/v1/runs", {
    method: "POST", body: text,
    headers: authHeaders({ "Content-Type": isJson ? "application/json" : "application/toml" }),
  });
  const body = await r.json().catch(() => ({}));
  if (r.status === 202) {
    $("#submit-status").textContent = `Run ${body.id} accepted (${body.state}).`;
    await refreshRuns();
    selectRun(body.id);
    return;
  }
  $("#submit-status").textContent = `Refused: HTTP ${r.status}`;
  const detail = Array.isArray(body.detail) ? body.detail : [{ loc: "", msg: body.detail ?? r.statusText }];
  for (const d of detail) {
    const li = document.createElement("li");
    if (d.loc) { const c = document.createElement("code"); c.textContent = d.loc; li.append(c, ": "); }
    li.append(d.msg);
    errors.append(li);
  }
}

/* ---- start ------------------------------------------------------------------------------- */

window.addEventListener("DOMContentLoaded", () => {
  const saved = localStorage.getItem("femdem-token");
  if (saved) $("#token").value = saved;
  $("#token").addEventListener("change", () => localStorage.setItem("femdem-token", $("#token").value));
  $("#submit-form").addEventListener("submit", submitScene);
  window.addEventListener("resize", redraw);
  redraw();
  loadExamples();
  refreshRuns();
  refreshStats();
  setInterval(refreshRuns, 1000);
  setInterval(refreshStats, 2000);
});
