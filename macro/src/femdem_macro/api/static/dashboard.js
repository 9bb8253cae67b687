/* femdem dashboard: runs, and for the selected run its curves (SSE), Newton history, Gauss-point
   map, log, downloads and ETA; the workers and throughput; submit, cancel and resume. */
"use strict";

const $ = sel => document.querySelector(sel);
const TERMINAL = new Set(["completed", "stopped", "failed", "cancelled"]);
const LOG_MAX = 500;
const state = {
  runs: [], selected: null, source: null, points: [], charts: null,
  mesh: null, fieldSteps: [], fieldsCache: new Map(), mapStep: null, newton: [],
  liveTimer: null, filesTimer: 0, lastJob: {},
};

function authHeaders(extra = {}) {
  const token = $("#token").value.trim();
  return token ? { ...extra, Authorization: `Bearer ${token}` } : extra;
}

function fmtNum(v, digits = 3) {
  return v === null || v === undefined ? "–" : Number(v).toPrecision(digits);
}

function fmtDuration(s) {
  if (!Number.isFinite(s)) return "–";
  if (s < 90) return `${s.toFixed(s < 10 ? 1 : 0)} s`;
  if (s < 5400) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
}

function fmtBytes(n) {
  return n < 1024 ? `${n} B` : n < 1048576 ? `${(n / 1024).toFixed(1)} KiB` : `${(n / 1048576).toFixed(1)} MiB`;
}

async function getJson(url) {
  const r = await fetch(url);
  if (!r.ok) return null;
  return r.json();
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
    <td>${run.step ?? "–"} <span class="muted">(${fmtNum(run.load_factor)})</span></td><td>${run.newton_iterations ?? "–"}</td>
    <td class="actions"></td>`;
  tr.querySelector(".run-name").textContent = run.name || "(unnamed)";
  // why a run stopped early or failed is shown in the row itself, not only in a tooltip
  const reason = runReason(run);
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

const runReason = run => (run.state === "stopped" ? run.stop_reason : run.state === "failed" ? run.error : null);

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
  if (sel) showRun(sel);
}

/* ---- the selected run: facts, ETA, error, downloads ---------------------------------------- */

function costText(cost) {
  if (!cost) return "";
  return `DEM ${cost.dem_s.toFixed(2)} s · transport ${cost.transport_s.toFixed(2)} s · store ${cost.store_s.toFixed(2)} s · FE ${cost.fe_s.toFixed(2)} s · idle ${cost.idle_s.toFixed(2)} s`;
}

/** ETA of a running run: the wall time per unit of load factor so far times what is left,
    (1 − λ) · t_wall / λ, with λ and t_wall of its latest converged step. */
function etaText(run) {
  const last = state.points[state.points.length - 1];
  if (run.state === "completed" || TERMINAL.has(run.state)) {
    const t0 = Date.parse(run.started_at), t1 = Date.parse(run.finished_at);
    return Number.isFinite(t1 - t0) ? `${run.state} after ${fmtDuration((t1 - t0) / 1000)}` : run.state;
  }
  if (run.state !== "running") return run.state === "queued" ? "waiting for a free run slot" : "";
  if (!last || !(last.load_factor > 0) || last.wall_time_s == null) return "ETA: after the first converged step";
  const eta = (1 - last.load_factor) * last.wall_time_s / last.load_factor;
  return `ETA ≈ ${fmtDuration(eta)} (λ = ${last.load_factor.toFixed(3)} after ${fmtDuration(last.wall_time_s)})`;
}

function showRun(run) {
  $("#plot-title").textContent = `— ${run.name || ""} ${run.id}`;
  const st = $("#run-state");
  st.textContent = run.state; st.className = `state ${run.state}`;
  $("#run-progress").textContent = `step ${run.step ?? "–"} · λ ${fmtNum(run.load_factor)} · ${Math.round(100 * (run.progress || 0))} %`;
  const eta = $("#run-eta");
  eta.textContent = etaText(run);
  eta.dataset.state = run.state;
  $("#plot-cost").textContent = costText(run.cost);
  const box = $("#run-error");
  const reason = runReason(run);
  box.hidden = !reason;
  box.className = `run-error ${run.state}`;
  box.textContent = reason ? `${run.state === "failed" ? "Failed" : "Stopped"}: ${reason}` : "";
  const now = Date.now();
  const ended = TERMINAL.has(run.state);
  if (ended !== state.filesEnded || now - state.filesTimer > 5000) {
    state.filesTimer = now; state.filesEnded = ended;
    refreshDownloads(run.id);
  }
}

async function refreshDownloads(runId) {
  const files = await getJson(`/v1/runs/${runId}/files`);
  if (!files || runId !== state.selected) return;
  const items = [];
  const link = (href, text, note = "") => {
    const li = document.createElement("li"), a = document.createElement("a");
    a.href = href; a.textContent = text;
    li.append(a);
    if (note) { const s = document.createElement("span"); s.className = "muted"; s.textContent = ` ${note}`; li.append(s); }
    items.push(li);
  };
  if (files.count) link(files.archive_url, "archive.zip", "(all files)");
  link(`/v1/runs/${runId}/curve?format=csv`, "curve.csv");
  if (state.fieldSteps.length) { link("#", "fields.csv", "(the map's step)"); items[items.length - 1].id = "dl-fields"; }
  for (const f of files.data) link(f.url, f.path, `(${fmtBytes(f.size)})`);
  $("#downloads").replaceChildren(...items);
  fieldsLink();
}

/** The fields CSV link follows the map's step. */
function fieldsLink() {
  const a = $("#dl-fields a");
  if (!a || state.mapStep == null) return;
  a.href = `/v1/runs/${state.selected}/fields/${state.mapStep}?format=csv`;
  a.textContent = `fields-${state.mapStep}.csv`;
}

/* ---- live curves, Newton history, map ------------------------------------------------------ */

function redraw() {
  if (!state.charts) return;
  Charts.updateCurves(state.charts, state.points);
  $("#plot").dataset.points = String(state.points.length);
  $("#plot-count").textContent = String(state.points.length);
}

function addStep(step) {
  while (state.points.length && state.points[state.points.length - 1].step >= step.step) state.points.pop();
  state.points.push(step);
}

/** The Newton history and the field steps, at most every 400 ms while steps come in. */
function scheduleLive() {
  if (state.liveTimer) return;
  state.liveTimer = setTimeout(() => { state.liveTimer = null; refreshLive(); }, 400);
}

async function refreshLive() {
  const runId = state.selected;
  if (!state.points.length) return;  // no converged step: no step records to read yet
  const [newton, index] = await Promise.all([getJson(`/v1/runs/${runId}/newton`), getJson(`/v1/runs/${runId}/fields`)]);
  if (runId !== state.selected) return;
  if (newton) { state.newton = newton.steps; drawResiduals(); }
  if (index && index.steps.length) {
    state.fieldSteps = index.steps;
    const slider = $("#map-step");
    slider.min = "0"; slider.max = String(index.steps.length - 1);
    if ($("#map-follow").checked || state.mapStep == null) setMapStep(index.steps[index.steps.length - 1]);
  }
}

function drawResiduals() {
  const n = Charts.updateResiduals(state.charts, state.newton, $("#resid-key").value);
  $("#resid-plot").dataset.steps = String(n);
}

function setMapStep(step) {
  state.mapStep = step;
  const i = state.fieldSteps.indexOf(step);
  if (i >= 0) $("#map-step").value = String(i);
  $("#map-step-label").textContent = `${step} of ${state.fieldSteps[state.fieldSteps.length - 1]}`;
  if (!$("#dl-fields")) state.filesTimer = 0;  // the downloads get the fields link at the next refresh
  fieldsLink();
  drawMap();
}

async function fieldsOf(runId, step) {
  const key = `${runId}:${step}`;
  if (!state.fieldsCache.has(key)) {
    const answer = await getJson(`/v1/runs/${runId}/fields/${step}`);
    if (!answer) return null;
    if (answer.source === "results.json" || answer.state !== "running") state.fieldsCache.set(key, answer);
    return answer;
  }
  return state.fieldsCache.get(key);
}

async function drawMap() {
  const runId = state.selected, step = state.mapStep;
  const canvas = $("#map-canvas"), note = $("#map-note"), map = $("#map");
  if (!state.mesh) { MeshMap.message(canvas, "no mesh for this run"); return; }
  if (step == null) { MeshMap.message(canvas, "no Gauss-point fields yet"); return; }
  const answer = await fieldsOf(runId, step);
  if (runId !== state.selected || step !== state.mapStep || !answer) return;
  const select = $("#map-field");
  const choices = MeshMap.choices(answer.fields);
  const have = [...select.options].map(o => o.value).join();
  if (have !== choices.map(c => c.name).join()) {
    const keep = select.value;
    select.replaceChildren(...choices.map(c => Object.assign(document.createElement("option"), { value: c.name, textContent: c.label })));
    if (choices.some(c => c.name === keep)) select.value = keep;
  }
  const name = select.value;
  const vals = name ? MeshMap.values(answer.fields, name) : null;
  if (!vals || vals.length !== state.mesh.gauss_points.length) {
    MeshMap.message(canvas, vals ? `${vals.length} values for ${state.mesh.gauss_points.length} Gauss points: not this mesh's` : "no drawable field");
    return;
  }
  const range = MeshMap.draw(canvas, state.mesh, vals, name);
  map.dataset.step = String(step);
  map.dataset.field = name;
  map.dataset.range = `${range.min},${range.max}`;
  map.dataset.draws = String(Number(map.dataset.draws) + 1);
  note.textContent = `step ${step}: ${select.selectedOptions[0]?.textContent ?? name} from ${fmtNum(range.min, 4)} to ${fmtNum(range.max, 4)} · ${state.mesh.cells.length} ${state.mesh.element ?? ""} cells, ${vals.length} Gauss points`;
}

/* ---- log ----------------------------------------------------------------------------------- */

function logLine(ev, type, seq) {
  const li = document.createElement("li");
  li.className = `log-${type}`;
  let text;
  if (type === "step") {
    text = `step ${ev.step} converged: λ = ${fmtNum(ev.load_factor, 4)}, ${ev.newton_iterations ?? "?"} Newton iterations, q = ${fmtNum(ev.deviatoric_stress, 4)} Pa, εᵥ = ${fmtNum(ev.volumetric_strain, 3)}`;
  } else if (type === "state") {
    text = `state: ${ev.state}${ev.reason ? ` — ${ev.reason}` : ""}`;
    if (ev.state === "failed") li.classList.add("log-error");
  } else {
    text = ev.message ?? JSON.stringify(ev);
  }
  li.textContent = `#${seq} ${text}`;
  const log = $("#log");
  const atEnd = log.scrollTop + log.clientHeight >= log.scrollHeight - 4;
  log.append(li);
  while (log.children.length > LOG_MAX) log.firstChild.remove();
  log.dataset.count = String(Number(log.dataset.count) + 1);
  if (atEnd) log.scrollTop = log.scrollHeight;
}

/* ---- selection ----------------------------------------------------------------------------- */

function selectRun(runId) {
  if (state.selected === runId && state.source) return;
  if (state.source) state.source.close();
  Object.assign(state, { selected: runId, points: [], mesh: null, fieldSteps: [], mapStep: null, newton: [], filesTimer: 0 });
  state.fieldsCache.clear();
  $("#plot").dataset.streamState = "";
  $("#log").replaceChildren(); $("#log").dataset.count = "0";
  $("#downloads").replaceChildren();
  $("#map-step").max = "0"; $("#map-step-label").textContent = "–";
  $("#map").dataset.step = "";
  $("#map-field").replaceChildren();
  $("#map-note").textContent = "";
  redraw();
  drawResiduals();
  const run = state.runs.find(r => r.id === runId);
  if (run) showRun(run);
  document.querySelectorAll("#runs tbody tr").forEach(tr => tr.classList.toggle("selected", tr.dataset.runId === runId));
  getJson(`/v1/runs/${runId}/mesh`).then(mesh => {
    if (runId !== state.selected) return;
    state.mesh = mesh;
    drawMap();
  });
  const source = new EventSource(`/v1/runs/${runId}/events`);
  state.source = source;
  source.addEventListener("step", ev => {
    addStep(JSON.parse(ev.data)); redraw(); scheduleLive();
    logLine(JSON.parse(ev.data), "step", ev.lastEventId);
  });
  source.addEventListener("log", ev => logLine(JSON.parse(ev.data), "log", ev.lastEventId));
  source.addEventListener("state", ev => {
    const data = JSON.parse(ev.data);
    logLine(data, "state", ev.lastEventId);
    $("#plot").dataset.streamState = data.state;
    if (TERMINAL.has(data.state)) {
      source.close();
      if (state.source === source) state.source = null;
      scheduleLive();
    }
    refreshRuns();
  });
}

/* ---- workers and stats --------------------------------------------------------------------- */

function workerRow(w) {
  const tr = document.createElement("tr");
  const wstate = w.state ?? (w.draining ? "draining" : w.in_flight ? "busy" : "idle");
  tr.dataset.worker = w.name;
  tr.dataset.state = wstate;
  const jobs = w.jobs ?? [];
  if (jobs.length) state.lastJob[w.name] = jobs[0];
  const job = jobs[0] ?? state.lastJob[w.name];
  tr.innerHTML = `<td class="worker-name"></td><td><span class="state worker-${wstate}">${wstate}</span></td>
    <td>${w.in_flight ?? "–"} / ${w.capacity ?? "–"}</td><td class="job"></td>`;
  tr.querySelector(".worker-name").textContent = w.name;
  const cell = tr.querySelector(".job");
  if (job) {
    cell.textContent = `${jobs.length ? "" : "last: "}${job.id}${job.run ? ` (${job.run})` : ""}${jobs.length > 1 ? ` +${jobs.length - 1}` : ""}`;
    cell.classList.toggle("muted", !jobs.length);
    cell.classList.toggle("this-run", job.run === state.selected);
  } else cell.textContent = "–";
  return tr;
}

async function refreshWorkers() {
  const answer = await getJson("/v1/workers").catch(() => null);
  if (!answer) return;
  $("#workers tbody").replaceChildren(...answer.data.map(workerRow));
  $("#workers-empty").hidden = answer.count > 0;
  $("#workers-count").textContent = `(${answer.count})`;
}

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
  state.charts = Charts.create();
  $("#resid-key").addEventListener("change", drawResiduals);
  $("#map-field").addEventListener("change", drawMap);
  $("#map-step").addEventListener("input", () => {
    $("#map-follow").checked = false;
    const step = state.fieldSteps[Number($("#map-step").value)];
    if (step != null) setMapStep(step);
  });
  $("#map-follow").addEventListener("change", () => {
    if ($("#map-follow").checked && state.fieldSteps.length) setMapStep(state.fieldSteps[state.fieldSteps.length - 1]);
  });
  let resizeTimer = null;
  window.addEventListener("resize", () => { clearTimeout(resizeTimer); resizeTimer = setTimeout(drawMap, 150); });
  redraw();
  drawMap();
  loadExamples();
  refreshRuns();
  refreshStats();
  refreshWorkers();
  setInterval(refreshRuns, 1000);
  setInterval(refreshStats, 2000);
  setInterval(refreshWorkers, 1000);
});
