// The operator page of idopt: run picker and controls, live charts, alarm panel, status strip.
//
// Modules (no build step, all served from /static/):
//   api.js     token (#token=... -> sessionStorage), REST calls, errors in words
//   stream.js  reconnecting websocket (backoff, resume_from, fresh snapshot on a gap)
//   charts.js  Plotly charts: newPlot once, extendTraces per cycle, react after a snapshot
//   alarms.js  alarm panel, acknowledge/shelve dialog, audit trail
//
// The watched run or group is kept in the address (?run=<id> or ?group=<id>), so a reload comes
// back to it and back-fills the charts from the stream's snapshot.
//
// Test hook (read-only): window.idoptPage.state() returns
//   { view: {kind: "run"|"group", id} | null,
//     runs: [{id, algorithm, status, records, lastSeq, connection, snapshots, reconnects}],
//     beliefPoints: {<run id>: points in that run's belief chart (as Plotly holds them)},
//     lastSeq: {<run id>: last seq seen}, connection: "idle"|"connecting"|"open"|"reconnecting"|"failed",
//     alarms: {connection, lastSeq, shown, unacknowledged, audit}, renders: <chart updates done> }

import { api, fieldsOf, initToken, showError } from "./api.js";
import { AlarmPanel } from "./alarms.js";
import { Dashboard, algoStyle } from "./charts.js";
import { CONNECTION_ICON, Stream } from "./stream.js";

const $ = (id) => document.getElementById(id);
const ALGO_ORDER = { baseline: 0, ecm: 1, jsdr: 2 };
const STATUS_ICON = { created: "○", running: "▶", paused: "⏸", advisory: "◇", finished: "■", stopped: "■", failed: "✖" };
const num = (v) => (typeof v === "number" && Number.isFinite(v) ? v : null);

const page = {
  view: null, // {kind, id}
  runs: [], // run views
  dashboard: null,
  generation: 0,
  renderTimer: null,
  rendering: false,
  renderAgain: false,
  renders: 0,
  scenarios: [],
  alarms: null,
};

// ---- run views and their streams ------------------------------------------------------------------

function runView(runOut) {
  return { id: runOut.id, run: { ...runOut }, info: runOut.info, records: [], cumProduction: [], stream: null };
}

function recomputeCumulative(rv) {
  let total = 0;
  rv.cumProduction = rv.records.map((r) => {
    total += num(r.production) ?? 0;
    return total;
  });
}

function handlers(rv) {
  return {
    onSnapshot(msg) {
      rv.run = { ...msg.run };
      if (msg.run.info) rv.info = msg.run.info;
      rv.records = [...msg.cycles].sort((a, b) => a.cycle - b.cycle);
      recomputeCumulative(rv);
      for (const a of msg.alarms || []) page.alarms.upsert(a);
      if (page.dashboard) page.dashboard.markReset();
      scheduleRender();
    },
    onMessage(msg) {
      if (msg.type === "cycle") {
        const rec = msg.data || {};
        if (rec.cycle === undefined) rec.cycle = msg.cycle;
        const n = rv.records.length;
        if (rec.cycle === n + 1) {
          rv.records.push(rec);
          rv.cumProduction.push((n ? rv.cumProduction[n - 1] : 0) + (num(rec.production) ?? 0));
        } else if (rec.cycle >= 1 && rec.cycle <= n) {
          rv.records[rec.cycle - 1] = rec;
          recomputeCumulative(rv);
          if (page.dashboard) page.dashboard.markReset();
        } else {
          rv.stream.refresh(`cycle gap: have ${n}, got ${rec.cycle}`);
          return;
        }
        rv.run.cycles = Math.max(rv.run.cycles || 0, rec.cycle);
        if (rec.plant_state === "shutdown" && rv.run.shutdown_cycle == null) rv.run.shutdown_cycle = rec.cycle - 1;
        for (const a of msg.alarms || []) page.alarms.upsert(a);
      } else if (msg.type === "status") {
        rv.run.status = msg.status;
        if (typeof msg.cycles === "number") rv.run.cycles = msg.cycles;
        if (msg.error) rv.run.error = msg.error;
      } else if (msg.type === "alarm") {
        if (msg.alarm) page.alarms.upsert(msg.alarm);
        if (msg.audit) page.alarms.addAudit([msg.audit]);
      }
      scheduleRender();
    },
    onState() {
      renderStrip();
    },
  };
}

function closeView() {
  for (const rv of page.runs) if (rv.stream) rv.stream.close();
  if (page.dashboard) page.dashboard.destroy();
  page.dashboard = null;
  page.runs = [];
  page.view = null;
}

function setAddress(kind, id) {
  const q = new URLSearchParams(location.search);
  q.delete("run");
  q.delete("group");
  if (kind) q.set(kind, String(id));
  const qs = q.toString();
  history.replaceState(history.state, "", `${location.pathname}${qs ? `?${qs}` : ""}${location.hash}`);
}

/** Watch a run or a comparison group: charts, streams, address. Returns true when it opened. */
async function openView(kind, id, errorRegion) {
  const gen = ++page.generation;
  let runs;
  try {
    if (kind === "group") runs = (await api("GET", `/api/groups/${id}`)).runs;
    else runs = [await api("GET", `/api/runs/${id}`)];
  } catch (exc) {
    showError(errorRegion, exc, `Could not open ${kind} ${id}`);
    if (!page.view) setAddress(null);
    return false;
  }
  if (gen !== page.generation) return false;
  showError(errorRegion, null);
  closeView();
  runs.sort((a, b) => (ALGO_ORDER[a.algorithm] ?? 9) - (ALGO_ORDER[b.algorithm] ?? 9) || a.id - b.id);
  page.view = { kind, id: Number(id) };
  page.runs = runs.map(runView);
  setAddress(kind, id);
  $("dashboard").classList.add("has-charts");
  page.dashboard = new Dashboard($("dashboard"), kind, page.runs);
  page.dashboard.build();
  for (const rv of page.runs) rv.stream = new Stream(`/ws/runs/${rv.id}`, handlers(rv)).open();
  updateWatching();
  updateControls();
  scheduleRender();
  page.alarms.render();
  return true;
}

// ---- rendering ----------------------------------------------------------------------------------------

function scheduleRender() {
  if (page.renderTimer) return;
  page.renderTimer = setTimeout(render, 60);
}

async function render() {
  page.renderTimer = null;
  if (page.rendering) {
    page.renderAgain = true;
    return;
  }
  page.rendering = true;
  const dashboard = page.dashboard;
  try {
    if (dashboard) {
      await dashboard.update();
      page.renders += 1;
    }
  } catch (exc) {
    if (dashboard === page.dashboard) console.error("chart update failed", exc);
  } finally {
    page.rendering = false;
  }
  renderStrip();
  if (page.renderAgain) {
    page.renderAgain = false;
    scheduleRender();
  }
}

function sinceLastChange(records) {
  if (!records.length) return null;
  const last = records[records.length - 1];
  let i = records.length - 1;
  while (i > 0 && records[i - 1].identified === last.identified) i -= 1;
  return { from: records[i].cycle, cycles: last.cycle - records[i].cycle + 1, start: i === 0 };
}

/** How close the shutdown rule is, and when maintenance is due (from the run's info). */
function ruleText(rv, last) {
  const info = rv.run.info || {};
  const parts = [];
  const rule = info.shutdown;
  if (rule) {
    let streak = 0;
    for (let i = rv.records.length - 1; i >= 0 && rv.records[i].identified === rule.model; i -= 1) streak += 1;
    parts.push(`${rule.model} ${streak} of ${rule.consecutive} in a row`);
  }
  const m = info.maintenance || {};
  if (num(m.cycle) !== null && num(last.plant_cycle) !== null) {
    parts.push(`maintenance due at cycle ${last.cycle + (m.cycle - last.plant_cycle)}`);
  }
  return parts.length ? ` · ${parts.join(" · ")}` : "";
}

function plantText(rv) {
  const last = rv.records[rv.records.length - 1];
  const ended = ["finished", "stopped", "failed"].includes(rv.run.status);
  if (!last) return { text: "—", state: "unknown" };
  if (last.plant_state === "shutdown") {
    const at = rv.run.shutdown_cycle ?? "?";
    const after = (rv.run.info?.maintenance || {}).after_shutdown;
    const waiting = num(after) !== null && num(at) !== null ? `repair at cycle ${at + after}` : "awaiting maintenance";
    return { text: `■ SHUT DOWN at cycle ${at} — ${ended ? "run ended" : waiting}`, state: "shutdown" };
  }
  const repairedAt = num(last.plant_cycle) !== null && last.plant_cycle !== last.cycle ? last.cycle - last.plant_cycle : null;
  const repaired = repairedAt !== null ? ` (unit replaced at cycle ${repairedAt})` : "";
  if (ended) return { text: `run ${rv.run.status} at cycle ${last.cycle}; plant was running${repaired}`, state: "ended" };
  return { text: `▶ running${repaired}${ruleText(rv, last)}`, state: "running" };
}

function cell(text, field, cls) {
  const td = document.createElement("td");
  td.textContent = text;
  td.dataset.field = field;
  if (cls) td.className = cls;
  return td;
}

function aggregateConnection() {
  if (!page.runs.length) return { state: "idle", text: "not connected" };
  const states = page.runs.map((rv) => (rv.stream ? rv.stream.state : "idle"));
  const n = page.runs.length;
  const open = states.filter((s) => s === "open").length;
  if (states.includes("failed")) {
    const bad = page.runs.find((rv) => rv.stream && rv.stream.state === "failed");
    return { state: "failed", text: `stream failed: ${bad.stream.detail}` };
  }
  if (open === n) return { state: "open", text: n > 1 ? `live (${n} streams)` : "live" };
  if (states.includes("reconnecting")) {
    const rv = page.runs.find((r) => r.stream && r.stream.state === "reconnecting");
    return { state: "reconnecting", text: `reconnecting — ${rv.stream.detail}` };
  }
  return { state: "connecting", text: `connecting (${open}/${n} live)` };
}

function renderStrip() {
  const conn = aggregateConnection();
  const connEl = $("conn-status");
  connEl.dataset.state = conn.state;
  connEl.querySelector(".conn-icon").textContent = CONNECTION_ICON[conn.state] || "○";
  connEl.querySelector(".conn-text").textContent = conn.text;
  const body = $("strip-rows");
  if (!page.runs.length) {
    if (!body.querySelector(".empty")) {
      const tr = document.createElement("tr");
      const td = cell("no run watched", "none", "empty");
      td.colSpan = 8;
      tr.append(td);
      body.replaceChildren(tr);
    }
    return;
  }
  const rows = page.runs.map((rv) => {
    const tr = document.createElement("tr");
    tr.dataset.testid = "status-row";
    tr.dataset.runId = String(rv.id);
    tr.dataset.algorithm = rv.run.algorithm;
    const last = rv.records[rv.records.length - 1];
    const st = algoStyle(rv.run.algorithm);
    const runCell = cell("", "run");
    const swatch = document.createElement("span");
    swatch.className = `algo-swatch algo-${rv.run.algorithm}`;
    swatch.setAttribute("aria-hidden", "true");
    swatch.textContent = { circle: "●", square: "■", diamond: "◆" }[st.symbol] || "●";
    swatch.style.color = st.colour;
    runCell.append(swatch, ` #${rv.id} ${st.label}`);
    const status = `${STATUS_ICON[rv.run.status] || ""} ${rv.run.status}${rv.run.error ? `: ${rv.run.error}` : ""}`;
    let identified = "—";
    if (last && last.identified) {
      const p = last.belief ? num(last.belief[last.identified]) : null;
      identified = `${last.identified}${p !== null ? ` (p = ${p.toFixed(3)})` : ""}`;
    } else if (last && last.plant_state === "shutdown") identified = "— (no belief while shut down)";
    else if (last) identified = "none";
    const since = sinceLastChange(rv.records);
    const sinceText = since ? `${since.cycles} cycle${since.cycles === 1 ? "" : "s"} (${since.start ? "since the start"
      : `since cycle ${since.from}`})` : "—";
    const plant = plantText(rv);
    const plantCell = cell(plant.text, "plant", `plant plant-${plant.state}`);
    plantCell.dataset.state = plant.state;
    const s = rv.stream ? rv.stream.state : "idle";
    const streamCell = cell(`${CONNECTION_ICON[s] || ""} ${s}${rv.stream && rv.stream.detail ? ` (${rv.stream.detail})` : ""}`,
      "stream", `conn small`);
    streamCell.dataset.state = s;
    tr.append(runCell, cell(status, "status", `status status-${rv.run.status}`),
      cell(`${last ? last.cycle : 0} / ${rv.run.horizon}`, "cycle"), cell(identified, "identified", "identified"),
      cell(sinceText, "since"), plantCell,
      cell(last ? (last.true_state ? last.true_state.replaceAll("->", "→") : "—") : "—", "true-state"), streamCell);
    return tr;
  });
  body.replaceChildren(...rows);
}

function updateWatching() {
  const w = $("watching");
  if (!page.view) {
    w.textContent = "Nothing watched: start a run or pick one below.";
    return;
  }
  const r = page.runs[0].run;
  w.textContent = page.view.kind === "group"
    ? `Watching comparison group #${page.view.id}: ${r.scenario}, seed ${r.seed} (baseline, ECM, JSDR)`
    : `Watching run #${r.id}: ${r.scenario}, ${algoStyle(r.algorithm).label}, seed ${r.seed}`;
  document.title = `idopt · ${page.view.kind} ${page.view.id} · ${r.scenario}`;
}

function updateControls() {
  const none = !page.view;
  for (const b of document.querySelectorAll("button[data-action]:not([data-alarm-id])")) b.disabled = none;
  $("pace-apply").disabled = none;
}

// ---- controls -------------------------------------------------------------------------------------------

const FIELD_INPUTS = { seed: "seed", pace: "pace", scenario: "scenario", algorithm: "algorithm" };

function markInvalid(names) {
  for (const id of Object.values(FIELD_INPUTS)) $(id).removeAttribute("aria-invalid");
  for (const n of names) if (FIELD_INPUTS[n]) $(FIELD_INPUTS[n]).setAttribute("aria-invalid", "true");
}

function creationBody(start) {
  const body = { scenario: $("scenario").value, start };
  const seed = $("seed").value.trim();
  if (seed !== "") body.seed = Number(seed);
  if ($("fast").checked) body.as_fast_as_possible = true;
  else if ($("pace").value.trim() !== "") body.pace = Number($("pace").value);
  const group = document.querySelector('input[name="mode"]:checked').value === "group";
  if (!group && $("algorithm").value) body.algorithm = $("algorithm").value;
  return { group, body };
}

async function create(start) {
  const region = $("new-run-error");
  const { group, body } = creationBody(start);
  if (!body.scenario) {
    showError(region, { message: "scenario: choose a scenario" }, "Missing");
    return;
  }
  const buttons = [$("start"), $("create")];
  buttons.forEach((b) => { b.disabled = true; });
  try {
    const out = await api("POST", group ? "/api/groups" : "/api/runs", body);
    showError(region, null);
    markInvalid([]);
    await openView(group ? "group" : "run", out.id, region);
    refreshWatchList();
  } catch (exc) {
    showError(region, exc, group ? "Could not create the comparison group" : "Could not create the run");
    markInvalid(fieldsOf(exc));
  } finally {
    buttons.forEach((b) => { b.disabled = false; });
  }
}

function applyRunOuts(list) {
  for (const out of list) {
    const rv = page.runs.find((r) => r.id === out.id);
    if (rv) {
      rv.run.status = out.status;
      rv.run.pace = out.pace;
    }
  }
  renderStrip();
}

async function control(action) {
  const region = $("control-error");
  if (!page.view) return;
  const { kind, id } = page.view;
  try {
    const out = await api("POST", kind === "group" ? `/api/groups/${id}/${action}` : `/api/runs/${id}/${action}`);
    applyRunOuts(kind === "group" ? out.runs : [out]);
    showError(region, null);
  } catch (exc) {
    showError(region, exc, `Could not ${action} ${kind} ${id}`);
  }
}

async function setPace() {
  const region = $("pace-error");
  if (!page.view) return;
  let body;
  if ($("pace-fast").checked) body = { as_fast_as_possible: true };
  else if ($("pace-change").value.trim() === "") {
    showError(region, { message: "pace: enter cycles per second, or tick 'as fast as possible'" }, "Missing");
    $("pace-change").setAttribute("aria-invalid", "true");
    return;
  } else body = { pace: Number($("pace-change").value) };
  $("pace-change").removeAttribute("aria-invalid");
  try {
    const outs = [];
    for (const rv of page.runs) {
      // eslint-disable-next-line no-await-in-loop
      outs.push(await api("PATCH", `/api/runs/${rv.id}`, body));
    }
    applyRunOuts(outs);
    showError(region, null);
  } catch (exc) {
    showError(region, exc, "Could not change the pace");
    if (fieldsOf(exc).includes("pace")) $("pace-change").setAttribute("aria-invalid", "true");
  }
}

async function loadScenarios() {
  const select = $("scenario");
  try {
    page.scenarios = await api("GET", "/api/scenarios");
  } catch (exc) {
    showError($("new-run-error"), exc, "Could not list the scenarios");
    return;
  }
  const previous = select.value;
  select.replaceChildren(...page.scenarios.map((s) => {
    const o = document.createElement("option");
    o.value = s.name;
    o.textContent = `${s.name} — ${s.case || "?"}, ${s.method || "?"}${s.cycles ? `, ${s.cycles} cycles` : ""}`
      + `${s.source === "uploaded" ? " (uploaded)" : ""}${s.valid ? "" : ` (cannot run here: ${unavailable(s)})`}`;
    o.disabled = !s.valid;
    if (!s.valid) o.title = (s.problems || []).join("\n");
    return o;
  }));
  const pick = page.scenarios.find((s) => s.name === previous && s.valid)
    || page.scenarios.find((s) => s.name === "cstr_paper" && s.valid) || page.scenarios.find((s) => s.valid);
  if (pick) select.value = pick.name;
  describeScenario();
}

/** Why a scenario cannot run here, in a few words (the whole problems are the option's title). */
function unavailable(s) {
  const problems = s.problems || [];
  if (problems.some((p) => p.includes("needs the reference data"))) return "needs the reference data";
  return problems.length ? problems[0] : "invalid";
}

function describeScenario() {
  const s = page.scenarios.find((x) => x.name === $("scenario").value);
  $("scenario-help").textContent = s ? `${s.description || ""}${s.algorithm ? ` Default algorithm: ${s.algorithm}.` : ""}`
    + `${s.problems && s.problems.length ? ` Problems: ${s.problems.join("; ")}` : ""}` : "";
}

async function refreshWatchList() {
  const select = $("watch-select");
  let runs;
  try {
    runs = await api("GET", "/api/runs");
  } catch (exc) {
    showError($("watch-error"), exc, "Could not list the runs");
    return;
  }
  const groups = new Map();
  const singles = [];
  for (const r of runs) {
    if (r.group_id != null) {
      if (!groups.has(r.group_id)) groups.set(r.group_id, []);
      groups.get(r.group_id).push(r);
    } else singles.push(r);
  }
  const options = [];
  const gOpt = document.createElement("optgroup");
  gOpt.label = "Comparison groups";
  for (const [gid, rs] of [...groups.entries()].sort((a, b) => b[0] - a[0])) {
    const o = document.createElement("option");
    o.value = `group:${gid}`;
    o.textContent = `Group #${gid}: ${rs[0].scenario}, seed ${rs[0].seed} — ${rs.map((r) => `${r.algorithm} ${r.status}`).join(", ")}`;
    gOpt.append(o);
  }
  const rOpt = document.createElement("optgroup");
  rOpt.label = "Runs";
  for (const r of singles.sort((a, b) => b.id - a.id)) {
    const o = document.createElement("option");
    o.value = `run:${r.id}`;
    o.textContent = `Run #${r.id}: ${r.scenario}, ${r.algorithm}, seed ${r.seed} — ${r.status} (${r.cycles}/${r.horizon})`;
    rOpt.append(o);
  }
  if (gOpt.children.length) options.push(gOpt);
  if (rOpt.children.length) options.push(rOpt);
  const previous = select.value;
  if (!options.length) {
    const o = document.createElement("option");
    o.value = "";
    o.textContent = "no runs yet";
    options.push(o);
  }
  select.replaceChildren(...options);
  if (previous && [...select.options].some((o) => o.value === previous)) select.value = previous;
  showError($("watch-error"), null);
}

function runLabel(runId) {
  const rv = page.runs.find((r) => r.id === runId);
  return rv ? `#${runId} ${algoStyle(rv.run.algorithm).label}` : `#${runId}`;
}

// ---- start -----------------------------------------------------------------------------------------------

function wire() {
  $("new-run").addEventListener("submit", (ev) => {
    ev.preventDefault();
    create(true);
  });
  $("create").addEventListener("click", () => create(false));
  $("scenario").addEventListener("change", describeScenario);
  const syncMode = () => {
    const group = document.querySelector('input[name="mode"]:checked').value === "group";
    $("algorithm").disabled = group;
    $("start").textContent = group ? "Start group" : "Start";
  };
  for (const r of document.querySelectorAll('input[name="mode"]')) r.addEventListener("change", syncMode);
  syncMode();
  const syncFast = () => {
    $("pace").disabled = $("fast").checked;
  };
  $("fast").addEventListener("change", syncFast);
  syncFast();
  $("pace-fast").addEventListener("change", () => {
    $("pace-change").disabled = $("pace-fast").checked;
  });
  for (const b of document.querySelectorAll("button[data-action]:not([data-alarm-id])")) {
    b.addEventListener("click", () => control(b.dataset.action));
  }
  $("pace-apply").addEventListener("click", setPace);
  $("watch-refresh").addEventListener("click", refreshWatchList);
  $("watch").addEventListener("click", () => {
    const v = $("watch-select").value;
    if (!v) {
      showError($("watch-error"), { message: "no run chosen: start one first" }, "Nothing to watch");
      return;
    }
    const [kind, id] = v.split(":");
    openView(kind, Number(id), $("watch-error"));
  });
}

async function main() {
  initToken();
  if (!window.Plotly) {
    showError($("new-run-error"), { message: "plotly.js did not load from /vendor/plotly.min.js" }, "Charts unavailable");
  }
  page.alarms = new AlarmPanel({
    runLabel,
    watched: () => new Set(page.runs.map((r) => r.id)),
  });
  wire();
  updateControls();
  page.alarms.start();
  await loadScenarios();
  refreshWatchList();
  const q = new URLSearchParams(location.search);
  if (q.get("group")) await openView("group", Number(q.get("group")), $("watch-error"));
  else if (q.get("run")) await openView("run", Number(q.get("run")), $("watch-error"));
}

window.idoptPage = Object.freeze({
  /** A read-only summary for tests and for curious operators (see the top of app.js). */
  state() {
    const beliefPoints = page.dashboard ? page.dashboard.beliefPoints() : {};
    const lastSeq = {};
    for (const rv of page.runs) lastSeq[rv.id] = rv.stream ? rv.stream.lastSeq : null;
    return {
      view: page.view ? { ...page.view } : null,
      runs: page.runs.map((rv) => ({
        id: rv.id, algorithm: rv.run.algorithm, status: rv.run.status, records: rv.records.length,
        lastSeq: rv.stream ? rv.stream.lastSeq : null, connection: rv.stream ? rv.stream.state : "idle",
        snapshots: rv.stream ? rv.stream.snapshots : 0, reconnects: rv.stream ? rv.stream.reconnects : 0,
      })),
      beliefPoints,
      lastSeq,
      connection: aggregateConnection().state,
      alarms: page.alarms ? page.alarms.state() : null,
      renders: page.renders,
    };
  },
});

main();
