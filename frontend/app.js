// @ts-check
// The operator console of idopt: fixed header (connection, the watched run, the alarm banner),
// state-aware run controls, numeric readouts, live charts, the alarm summary.
//
// Modules (no build step, all served from /static/; `tsc --noEmit` checks them, see frontend/README.md):
//   api.js      token (#token=... -> sessionStorage), REST calls, errors in words
//   consts.js   the service's constants (GET /api/console): states, priorities, the run life cycle
//   stream.js   reconnecting websocket (backoff, resume_from, fresh snapshot on a gap)
//   charts.js   Plotly charts, drawn once per animation frame within a time budget
//   readouts.js the numeric readout panel
//   alarms.js   alarm banner and table, acknowledge/shelve dialog, audit trail
//   icons.js    inline SVG icons and priority shapes
//
// The watched run or group is kept in the address (?run=<id> or ?group=<id>), so a reload comes
// back to it and back-fills the charts from the stream's snapshot. The test hook
// window.idoptPage.state() is described in frontend/README.md.

import { api, fieldsOf, initToken, showError, showOk } from "./api.js";
import { AlarmPanel, clock } from "./alarms.js";
import { Dashboard, algoStyle } from "./charts.js";
import { algorithm, consts, loadConsole, runStatus } from "./consts.js";
import { icon } from "./icons.js";
import { fmt, identifiedText, renderReadouts } from "./readouts.js";
import { CONNECTION_ICON, Stream } from "./stream.js";

/** @typedef {import("./types/cycle").CycleRecord} CycleRecord */
/** @typedef {import("./types/api").RunOut} RunOut */
/** @typedef {import("./types/api").AlarmOut} AlarmOut */
/** @typedef {import("./types/api").ScenarioSummary} ScenarioSummary */
/**
 * A watched run: what its stream said, and the stream.
 * @typedef {import("./charts.js").RunView & {stream: Stream | null, arrivals: number[],
 *   down: {records: number, status: string, at: number} | null}} WatchedRun
 */
/**
 * One cycle message on its way to the screen (for the benchmark: commit, receipt, draw, paint).
 * @typedef {{run: number, cycle: number, committed: number | null, received: number, drawn: number | null,
 *   painted: number | null}} Timing
 */

/** @param {string} id */
const $ = (id) => /** @type {any} */ (document.getElementById(id));
const ALGO_ORDER = /** @type {Record<string, number>} */ ({ baseline: 0, ecm: 1, jsdr: 2 });
const FORM_KEY = "idopt.newRun";
/** Milliseconds of chart drawing per animation frame (a long task is over 50). */
const FRAME_BUDGET_MS = 12;
const num = (/** @type {unknown} */ v) => (typeof v === "number" && Number.isFinite(v) ? v : null);

const page = {
  /** @type {{kind: "run" | "group", id: number} | null} */
  view: null,
  /** @type {WatchedRun[]} */
  runs: [],
  /** @type {Dashboard | null} */
  dashboard: null,
  generation: 0,
  frame: 0,
  renders: 0,
  /** @type {ScenarioSummary[]} */
  scenarios: [],
  /** @type {AlarmPanel | null} */
  alarms: null,
  /** @type {number | null} the cycle under the mouse in a chart */
  hover: null,
  /** @type {Timing[]} cycles received and not yet on screen */
  pending: [],
  /** @type {Timing[]} cycles on screen (the newest 5000) */
  timings: [],
  stale: false,
};

// ---- run views and their streams ------------------------------------------------------------------

/** @param {RunOut} runOut @returns {WatchedRun} */
function runView(runOut) {
  return { id: runOut.id, run: { ...runOut }, info: runOut.info, records: [], cumProduction: [], stream: null,
    arrivals: [], down: null };
}

/** @param {WatchedRun} rv */
function recomputeCumulative(rv) {
  let total = 0;
  rv.cumProduction = rv.records.map((r) => {
    total += num(r.production) ?? 0;
    return total;
  });
}

/** @param {WatchedRun} rv @returns {import("./stream.js").StreamHandlers} */
function handlers(rv) {
  return {
    onSnapshot(msg) {
      rv.run = { ...msg.run };
      if (msg.run.info) rv.info = msg.run.info;
      rv.records = [...msg.cycles].sort((a, b) => a.cycle - b.cycle);
      recomputeCumulative(rv);
      for (const a of msg.alarms || []) page.alarms?.upsert(a);
      if (page.dashboard) page.dashboard.markReset();
      scheduleFrame();
    },
    onMessage(msg) {
      if (msg.type === "cycle") {
        /** @type {CycleRecord} */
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
          rv.stream?.refresh(`cycle gap: have ${n}, got ${rec.cycle}`);
          return;
        }
        const now = Date.now();
        rv.arrivals.push(now);
        if (rv.arrivals.length > 20) rv.arrivals.shift();
        page.pending.push({ run: rv.id, cycle: rec.cycle, committed: num(msg.committed_at) !== null
          ? msg.committed_at * 1000 : null, received: performance.timeOrigin + performance.now(), drawn: null,
        painted: null });
        rv.run.cycles = Math.max(rv.run.cycles || 0, rec.cycle);
        if (rec.plant_state === "shutdown" && rv.run.shutdown_cycle == null) rv.run.shutdown_cycle = rec.cycle - 1;
        for (const a of msg.alarms || []) page.alarms?.upsert(a);
      } else if (msg.type === "status") {
        rv.run.status = msg.status;
        if (typeof msg.cycles === "number") rv.run.cycles = msg.cycles;
        if (msg.error) rv.run.error = msg.error;
        updateControls();
      } else if (msg.type === "alarm") {
        if (msg.alarm) page.alarms?.upsert(msg.alarm);
        if (msg.audit) page.alarms?.addAudit([msg.audit]);
      }
      scheduleFrame();
    },
    onState(state) {
      if (state !== "open" && !rv.down && rv.stream && rv.stream.lastMessageAt) {
        rv.down = { records: rv.records.length, status: rv.run.status, at: Date.now() };
      }
      if (state === "open" && rv.down) {
        const before = rv.down;
        rv.down = null;
        // The messages missed arrive right after the hello: say what changed once they are in.
        setTimeout(() => reconnected(rv, before), 700);
      }
      markStale();
      renderHeader();
    },
  };
}

/** What changed while the stream was down, in words. @param {WatchedRun} rv @param {{records: number, status: string, at: number}} before */
function reconnected(rv, before) {
  const parts = [];
  const got = rv.records.length - before.records;
  parts.push(`${got} cycle${got === 1 ? "" : "s"} arrived`);
  if (rv.run.status !== before.status) {
    const restarted = before.status === "running" && rv.run.status === "paused";
    parts.push(`run #${rv.id} is now ${runStatus(rv.run.status).text.toLowerCase()}${restarted
      ? " (the service restarted: press Resume to continue)" : ""}`);
  }
  const secs = Math.round((Date.now() - before.at) / 1000);
  showNotice(`Reconnected at ${clock(new Date().toISOString())} after ${secs} s: ${parts.join("; ")}.`);
  for (const id of ["control-error", "pace-error"]) showError($(id), null); // errors of before are stale
  updateControls();
}

/** @param {string} text */
function showNotice(text) {
  const n = $("notice");
  const close = document.createElement("button");
  close.type = "button";
  close.className = "small";
  close.textContent = "Dismiss";
  close.addEventListener("click", () => { n.hidden = true; });
  n.replaceChildren(icon("reconnect"), text, close);
  n.hidden = false;
}

function closeView() {
  for (const rv of page.runs) if (rv.stream) rv.stream.close();
  if (page.dashboard) page.dashboard.destroy();
  page.dashboard = null;
  page.runs = [];
  page.view = null;
  page.pending = [];
}

/** @param {string | null} kind @param {number} [id] */
function setAddress(kind, id) {
  const q = new URLSearchParams(location.search);
  q.delete("run");
  q.delete("group");
  if (kind) q.set(kind, String(id));
  const qs = q.toString();
  history.replaceState(history.state, "", `${location.pathname}${qs ? `?${qs}` : ""}${location.hash}`);
}

/** Watch a run or a comparison group: charts, streams, address. Returns true when it opened.
 * @param {"run" | "group"} kind @param {number} id @param {HTMLElement} errorRegion */
async function openView(kind, id, errorRegion) {
  const gen = ++page.generation;
  /** @type {RunOut[]} */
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
  page.dashboard = new Dashboard($("dashboard"), kind, page.runs, (cycle) => {
    page.hover = cycle;
    renderReadoutPanel();
  });
  page.dashboard.build();
  page.dashboard.onShown = scheduleFrame;
  page.dashboard.onDrawn = markDrawn;
  for (const rv of page.runs) rv.stream = new Stream(`/ws/runs/${rv.id}`, handlers(rv)).open();
  updateWatching();
  updateControls();
  scheduleFrame();
  page.alarms?.render();
  return true;
}

// ---- the frame loop --------------------------------------------------------------------------------

function scheduleFrame() {
  if (page.frame) return;
  page.frame = requestAnimationFrame(frame);
}

/** One animation frame: charts within the budget, then the header and the readouts (cheap DOM). */
function frame() {
  page.frame = 0;
  let left = false;
  const dashboard = page.dashboard;
  if (dashboard) {
    try {
      left = dashboard.update(FRAME_BUDGET_MS);
      page.renders += 1;
    } catch (exc) {
      console.error("chart update failed", exc);
    }
  }
  renderHeader();
  renderReadoutPanel();
  updateControls();
  markDrawn();
  if (left || (dashboard && page.pending.length)) scheduleFrame();
}

/** The cycles received before the dashboard's last finished round are drawn on every chart on
 * screen: they are on screen at the next paint. Called after each frame's drawing, and when a
 * round that Plotly finished in the frame's microtasks completes (the same task: that paint). */
function markDrawn() {
  const dashboard = page.dashboard;
  const completed = dashboard ? dashboard.completed : performance.timeOrigin + performance.now();
  if (!page.pending.length || page.pending[0].received > completed) return;
  const drawn = performance.timeOrigin + performance.now();
  const cut = page.pending.findIndex((t) => t.received > completed);
  const batch = cut < 0 ? page.pending : page.pending.slice(0, cut);
  page.pending = cut < 0 ? [] : page.pending.slice(cut);
  for (const t of batch) t.drawn = drawn;
  requestAnimationFrame(() => {
    const painted = performance.timeOrigin + performance.now();
    for (const t of batch) t.painted = painted;
    page.timings.push(...batch);
    if (page.timings.length > 5000) page.timings.splice(0, page.timings.length - 5000);
  });
}

// ---- header, readouts, stale marking ---------------------------------------------------------------

/** @param {WatchedRun[]} runs */
function aggregateConnection(runs = page.runs) {
  if (!runs.length) return { state: "idle", text: "no run watched" };
  const states = runs.map((rv) => (rv.stream ? rv.stream.state : "idle"));
  const n = runs.length;
  const open = states.filter((s) => s === "open").length;
  const bad = runs.find((rv) => rv.stream && rv.stream.state === "failed");
  if (bad && bad.stream) return { state: "failed", text: `stream failed: ${bad.stream.detail}` };
  if (open === n) return { state: "open", text: n > 1 ? `live (${n} streams)` : "live" };
  const down = runs.find((r) => r.stream && r.stream.state === "reconnecting");
  if (down && down.stream) return { state: "reconnecting", text: `STREAM LOST — reconnecting (${down.stream.detail})` };
  return { state: "connecting", text: `connecting (${open}/${n} live)` };
}

function markStale() {
  const conn = aggregateConnection();
  const stale = page.runs.length > 0 && conn.state !== "open" && page.runs.some((rv) => rv.stream && rv.stream.lastMessageAt);
  page.stale = stale;
  const dash = $("dashboard");
  dash.classList.toggle("stale", stale);
  $("readouts").classList.toggle("stale", stale);
  const label = dash.querySelector(".stale-label");
  if (label) {
    if (stale) {
      const last = Math.max(...page.runs.map((rv) => rv.stream?.lastMessageAt || 0));
      const cycles = page.runs.map((rv) => rv.records.length).join(", ");
      label.replaceChildren(icon("warning"), `Stale: no data since ${clock(new Date(last).toISOString())} `
        + `(cycle ${cycles}); reconnecting…`);
    } else label.replaceChildren();
  }
}

/** @param {Array<CycleRecord>} records */
function sinceLastChange(records) {
  if (!records.length) return null;
  const last = records[records.length - 1];
  let i = records.length - 1;
  while (i > 0 && records[i - 1].identified === last.identified) i -= 1;
  return { from: records[i].cycle, cycles: last.cycle - records[i].cycle + 1, start: i === 0 };
}

/** How close the shutdown rule is, and when maintenance is due (from the run's info).
 * @param {WatchedRun} rv @param {CycleRecord} last */
function ruleText(rv, last) {
  const info = rv.run.info || rv.info;
  const parts = [];
  const rule = /** @type {any} */ (info.shutdown);
  if (rule) {
    let streak = 0;
    for (let i = rv.records.length - 1; i >= 0 && rv.records[i].identified === rule.model; i -= 1) streak += 1;
    parts.push(`${rule.model} ${streak} of ${rule.consecutive} in a row`);
  }
  const m = /** @type {any} */ (info.maintenance || {});
  if (num(m.cycle) !== null && num(last.plant_cycle) !== null) {
    parts.push(`maintenance due at cycle ${last.cycle + (m.cycle - last.plant_cycle)}`);
  }
  return parts.join(" · ");
}

/** @param {WatchedRun} rv */
function plantText(rv) {
  const last = rv.records[rv.records.length - 1];
  const ended = runStatus(rv.run.status).ended;
  if (!last) return { text: "—", state: "unknown" };
  if (last.plant_state === "shutdown") {
    const at = rv.run.shutdown_cycle ?? "?";
    const after = /** @type {any} */ (rv.run.info?.maintenance || {}).after_shutdown;
    const waiting = num(after) !== null && typeof at === "number" ? `repair at cycle ${at + after}` : "awaiting maintenance";
    return { text: `SHUT DOWN at cycle ${at} — ${ended ? "run ended" : waiting}`, state: "shutdown" };
  }
  const repairedAt = num(last.plant_cycle) !== null && last.plant_cycle !== last.cycle ? last.cycle - last.plant_cycle : null;
  const repaired = repairedAt !== null ? ` (unit replaced at cycle ${repairedAt})` : "";
  if (ended) return { text: `plant was running${repaired}`, state: "ended" };
  const rule = ruleText(rv, last);
  return { text: `running${repaired}${rule ? ` · ${rule}` : ""}`, state: "running" };
}

/** @param {string} key @param {string} value @param {string} field */
function cell(key, value, field) {
  const span = document.createElement("span");
  span.className = "cell";
  span.dataset.field = field;
  const k = document.createElement("span");
  k.className = "k";
  k.textContent = key;
  const v = document.createElement("span");
  v.className = "v";
  v.textContent = value;
  span.append(k, v);
  return span;
}

/** @param {WatchedRun} rv */
function measuredPace(rv) {
  const a = rv.arrivals;
  if (a.length < 3 || Date.now() - a[a.length - 1] > 5000) return null;
  return (a.length - 1) / ((a[a.length - 1] - a[0]) / 1000);
}

/** Rebuild a part of the page only when what it shows changed: DOM changes cost style and layout
 * work in the next chart draw. @type {Record<string, string>} */
const shown = {};

/** @param {string} part @param {unknown} what */
function changed(part, what) {
  const key = JSON.stringify(what);
  if (shown[part] === key) return false;
  shown[part] = key;
  return true;
}

function renderHeader() {
  const conn = aggregateConnection();
  const sig = [conn, page.stale, page.runs.map((rv) => [rv.id, rv.run.status, rv.run.error, rv.run.pace, rv.records.length,
    rv.stream?.state, page.stale ? rv.stream?.lastMessageAt : 0, measuredPace(rv)?.toFixed(1)])];
  if (!changed("header", sig)) return;
  const connEl = $("conn-status");
  connEl.dataset.state = conn.state;
  connEl.classList.toggle("stale", page.stale);
  connEl.querySelector(".conn-icon").replaceChildren(icon(CONNECTION_ICON[/** @type {import("./stream.js").StreamState} */ (conn.state)] || "idle"));
  connEl.querySelector(".conn-text").textContent = conn.text;
  const cells = $("strip-cells");
  if (!page.runs.length) {
    cells.replaceChildren(cell("", "no run watched", "none"));
    return;
  }
  const rows = page.runs.map((rv) => {
    const row = document.createElement("span");
    row.className = "cellset";
    row.dataset.testid = "status-row";
    row.dataset.runId = String(rv.id);
    row.dataset.algorithm = rv.run.algorithm;
    const last = rv.records[rv.records.length - 1];
    const st = runStatus(rv.run.status);
    const plant = plantText(rv);
    const since = sinceLastChange(rv.records);
    const parts = [
      cell(`#${rv.id}`, algoStyle(rv.run.algorithm).label, "run"),
      cell("", `${st.text}${rv.run.error ? `: ${rv.run.error}` : ""}`, "status"),
      cell("cycle", `${last ? last.cycle : 0} / ${rv.run.horizon}`, "cycle"),
      cell("identified", identifiedText(rv, last), "identified"),
    ];
    if (since && page.runs.length === 1) {
      parts.push(cell("for", `${since.cycles} cycle${since.cycles === 1 ? "" : "s"}`, "since"));
    }
    const single = page.runs.length === 1;
    if (!rv.run.advisory && single) {
      parts.push(cell("true", last && last.true_state ? last.true_state.replaceAll("->", "→") : "—", "true-state"));
    }
    // In a group the header stays short: the plant only when it is abnormal (the readouts have the rest).
    if (single || plant.state === "shutdown") {
      const plantCell = cell("plant", plant.text, "plant");
      plantCell.dataset.state = plant.state;
      if (plant.state === "shutdown") plantCell.prepend(icon("stop"));
      parts.push(plantCell);
    }
    if (page.stale && rv.stream && rv.stream.lastMessageAt) {
      parts.push(cell("last data", clock(new Date(rv.stream.lastMessageAt).toISOString()), "last-data"));
    }
    row.append(...parts);
    return row;
  });
  cells.replaceChildren(...rows);
  const rv = page.runs[0];
  const measured = measuredPace(rv);
  $("pace-now").textContent = `Pace: ${rv.run.pace == null ? "as fast as possible" : `${fmt(rv.run.pace)} cycles/s set`}`
    + `${measured !== null && rv.run.status === "running" ? ` · ${fmt(measured)} cycles/s measured` : ""}`;
}

function renderReadoutPanel() {
  const box = $("readouts");
  if (!changed("readouts", [page.hover, page.runs.map((rv) => [rv.id, rv.records.length, rv.run.pace,
    rv.records.length ? rv.records[rv.records.length - 1].cycle : 0])])) return;
  if (!page.runs.length) {
    box.replaceChildren();
    return;
  }
  renderReadouts(box, page.runs, page.hover);
  const exp = document.createElement("button");
  exp.type = "button";
  exp.className = "small";
  exp.dataset.testid = "export-csv";
  exp.append(icon("download"), "Export CSV (every cycle)");
  exp.addEventListener("click", exportCsv);
  box.append(exp);
}

/** Every cycle of the watched runs as CSV (the charts draw long runs decimated; this has them all). */
function exportCsv() {
  const rows = [];
  /** @type {string[]} */
  let header = [];
  for (const rv of page.runs) {
    for (const r of rv.records) {
      /** @type {Record<string, unknown>} */
      const flat = { run: rv.id, algorithm: rv.run.algorithm, cycle: r.cycle, plant_cycle: r.plant_cycle,
        plant_state: r.plant_state, true_state: r.true_state, identified: r.identified, phi: r.phi,
        production: r.production, economic_gap: r.economic_gap,
        // the belief columns of a run that does not identify by them (the baseline) are a monitor
        belief_monitor_only: r.belief_monitor_only };
      for (const [group, values] of /** @type {[string, any][]} */ ([["belief", r.belief], ["u_applied", r.u_applied],
        ["u_next", r.u_next], ["margin", r.constraint_margins]])) {
        for (const [k, v] of Object.entries(values || {})) flat[`${group}:${k}`] = v;
      }
      if (!header.length) header = Object.keys(flat);
      rows.push(header.map((k) => (flat[k] === null || flat[k] === undefined ? "" : String(flat[k]))).join(","));
    }
  }
  const blob = new Blob([`${header.join(",")}\n${rows.join("\n")}\n`], { type: "text/csv" });
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = `idopt-${page.view ? `${page.view.kind}-${page.view.id}` : "runs"}.csv`;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

function updateWatching() {
  const w = $("watching");
  if (!page.view) {
    w.textContent = "Nothing watched: start a run or pick one.";
    return;
  }
  const r = page.runs[0].run;
  w.textContent = page.view.kind === "group"
    ? `Comparison group #${page.view.id}: ${r.scenario}, seed ${r.seed}`
    : `Run #${r.id}: ${r.scenario}, ${algorithm(r.algorithm).text}, seed ${r.seed}`;
  document.title = `idopt · ${page.view.kind} ${page.view.id} · ${r.scenario}`;
}

/** The control actions the watched runs' statuses allow (any run of a group). */
function allowedActions() {
  const out = new Set();
  for (const rv of page.runs) for (const a of runStatus(rv.run.status).actions) out.add(a);
  return out;
}

/** Every control is enabled only where the watched run's status allows it (the service's life cycle). */
function updateControls() {
  const allowed = allowedActions();
  const running = page.runs.some((rv) => rv.run.status === "running");
  const toggle = $("toggle");
  /** @type {string | null} */
  let action = null;
  if (running && allowed.has("pause")) action = "pause";
  else if (allowed.has("resume")) action = "resume";
  else if (allowed.has("start")) action = "start";
  if (!changed("controls", [action, running, [...allowed].sort(), page.runs.map((rv) => runStatus(rv.run.status).ended)])) return;
  toggle.dataset.action = action || "";
  toggle.disabled = !action;
  toggle.setAttribute("aria-pressed", String(running));
  const label = action === "pause" ? "Pause" : action === "resume" ? "Resume" : "Run";
  toggle.replaceChildren(icon(action === "pause" ? "pause" : "play"), label);
  toggle.title = running ? "Running: press to pause" : action ? "Paused or waiting: press to run" : "Nothing to run";
  toggle.dataset.state = running ? "running" : "stopped";
  for (const b of document.querySelectorAll("button[data-action]:not([data-alarm-id]):not(#toggle)")) {
    const btn = /** @type {HTMLButtonElement} */ (b);
    if (!btn.closest(".side")) continue;
    btn.disabled = !allowed.has(btn.dataset.action || "");
  }
  const live = page.runs.some((rv) => !runStatus(rv.run.status).ended);
  $("pace-apply").disabled = !live;
}

// ---- controls -------------------------------------------------------------------------------------------

const FIELD_INPUTS = { seed: "seed", pace: "pace", scenario: "scenario", algorithm: "algorithm" };

/** @param {string[]} names */
function markInvalid(names) {
  for (const id of Object.values(FIELD_INPUTS)) $(id).removeAttribute("aria-invalid");
  for (const n of names) if (n in FIELD_INPUTS) $(/** @type {any} */ (FIELD_INPUTS)[n]).setAttribute("aria-invalid", "true");
}

/** @param {boolean} start */
function creationBody(start) {
  /** @type {Record<string, unknown>} */
  const body = { scenario: $("scenario").value, start };
  const seed = $("seed").value.trim();
  if (seed !== "") body.seed = Number(seed);
  if ($("fast").checked) body.pace = null;
  else if ($("pace").value.trim() !== "") body.pace = Number($("pace").value);
  const group = /** @type {HTMLInputElement} */ (document.querySelector('input[name="mode"]:checked')).value === "group";
  if (!group && $("algorithm").value) body.algorithm = $("algorithm").value;
  return { group, body };
}

/** @param {boolean} start */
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

/** @param {RunOut[]} list */
function applyRunOuts(list) {
  for (const out of list) {
    const rv = page.runs.find((r) => r.id === out.id);
    if (rv) {
      rv.run.status = out.status;
      rv.run.pace = out.pace;
    }
  }
  updateControls();
  renderHeader();
}

/** @param {string} action */
async function control(action) {
  const region = $("control-error");
  if (!page.view || !action) return;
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
  /** @type {{pace: number | null}} */
  let body;
  if ($("pace-fast").checked) body = { pace: null };
  else if ($("pace-change").value.trim() === "") {
    showError(region, { message: "pace: enter cycles per second, or tick 'as fast as possible'" }, "Missing");
    $("pace-change").setAttribute("aria-invalid", "true");
    return;
  } else body = { pace: Number($("pace-change").value) };
  $("pace-change").removeAttribute("aria-invalid");
  try {
    const outs = [];
    for (const rv of page.runs.filter((r) => !runStatus(r.run.status).ended)) {
      // eslint-disable-next-line no-await-in-loop
      outs.push(await api("PATCH", `/api/runs/${rv.id}`, body));
    }
    applyRunOuts(outs);
    const what = body.pace === null ? "as fast as possible" : `${fmt(body.pace)} cycles/s`;
    showOk(region, `Pace set to ${what} for ${outs.map((o) => `run #${o.id}`).join(", ")}.`);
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
  const previous = select.value || (savedForm().scenario ?? "");
  select.replaceChildren(...page.scenarios.map((s) => {
    const o = document.createElement("option");
    o.value = s.name;
    const facts = [s.case, s.method, s.cycles ? `${s.cycles} cycles` : null].filter(Boolean).join(", ");
    o.textContent = `${s.name} — ${facts}${s.source === "uploaded" ? " (uploaded)" : ""}`
      + `${s.valid ? "" : ` (cannot run here: ${unavailable(s)})`}`;
    o.title = s.valid ? (s.description || s.name) : "";
    o.disabled = !s.valid;
    if (!s.valid) o.title = (s.problems || []).join("\n");
    return o;
  }));
  const pick = page.scenarios.find((s) => s.name === previous && s.valid)
    || page.scenarios.find((s) => s.name === "cstr_paper" && s.valid) || page.scenarios.find((s) => s.valid);
  if (pick) select.value = pick.name;
  describeScenario();
}

/** Why a scenario cannot run here, in a few words (the whole problems are the option's title).
 * @param {ScenarioSummary} s */
function unavailable(s) {
  const problems = s.problems || [];
  if (problems.some((p) => p.includes("needs the reference data"))) return "needs the reference data";
  return problems.length ? problems[0] : "invalid";
}

function describeScenario() {
  const s = page.scenarios.find((x) => x.name === $("scenario").value);
  $("scenario-help").textContent = s ? `${s.description || ""}${s.algorithm ? ` Default algorithm: ${s.algorithm}.` : ""}`
    + `${s.problems && s.problems.length ? ` Cannot run: ${s.problems.join("; ")}` : ""}` : "";
}

async function refreshWatchList() {
  const select = $("watch-select");
  /** @type {RunOut[]} */
  let runs;
  try {
    runs = await api("GET", "/api/runs");
  } catch (exc) {
    showError($("watch-error"), exc, "Could not list the runs");
    return;
  }
  /** @type {Map<number, RunOut[]>} */
  const groups = new Map();
  const singles = [];
  for (const r of runs) {
    if (r.group_id != null) {
      if (!groups.has(r.group_id)) groups.set(r.group_id, []);
      groups.get(r.group_id)?.push(r);
    } else singles.push(r);
  }
  const options = [];
  const gOpt = document.createElement("optgroup");
  gOpt.label = "Comparison groups";
  for (const [gid, rs] of [...groups.entries()].sort((a, b) => b[0] - a[0])) {
    const o = document.createElement("option");
    o.value = `group:${gid}`;
    o.textContent = `Group #${gid}: ${rs[0].scenario}, seed ${rs[0].seed} — ${rs.map((r) => `${r.algorithm} ${runStatus(r.status).text.toLowerCase()}`).join(", ")}`;
    gOpt.append(o);
  }
  const rOpt = document.createElement("optgroup");
  rOpt.label = "Runs";
  for (const r of singles.sort((a, b) => b.id - a.id)) {
    const o = document.createElement("option");
    o.value = `run:${r.id}`;
    o.textContent = `Run #${r.id}: ${r.scenario}, ${r.algorithm}, seed ${r.seed} — ${runStatus(r.status).text.toLowerCase()} (${r.cycles}/${r.horizon})`;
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

/** @param {number} runId */
function runLabel(runId) {
  const rv = page.runs.find((r) => r.id === runId);
  return rv ? `#${runId} ${algoStyle(rv.run.algorithm).label}` : `run #${runId}`;
}

// ---- the new-run form, remembered by this browser ------------------------------------------------------

function savedForm() {
  try {
    return JSON.parse(localStorage.getItem(FORM_KEY) || "{}");
  } catch {
    return {};
  }
}

function saveForm() {
  const mode = /** @type {HTMLInputElement} */ (document.querySelector('input[name="mode"]:checked')).value;
  localStorage.setItem(FORM_KEY, JSON.stringify({ mode, scenario: $("scenario").value, algorithm: $("algorithm").value,
    seed: $("seed").value, pace: $("pace").value, fast: $("fast").checked }));
}

function restoreForm() {
  const f = savedForm();
  if (f.mode) {
    const radio = /** @type {HTMLInputElement | null} */ (document.querySelector(`input[name="mode"][value="${f.mode}"]`));
    if (radio) radio.checked = true;
  }
  if (typeof f.algorithm === "string") $("algorithm").value = f.algorithm;
  if (typeof f.seed === "string") $("seed").value = f.seed;
  if (typeof f.pace === "string") $("pace").value = f.pace;
  if (typeof f.fast === "boolean") $("fast").checked = f.fast;
}

// ---- start -----------------------------------------------------------------------------------------------

/** @param {"process" | "alarms"} which */
function showTab(which) {
  for (const [name, tab, view] of /** @type {const} */ ([["process", "tab-process", "view-process"], ["alarms", "tab-alarms", "view-alarms"]])) {
    const on = name === which;
    $(tab).setAttribute("aria-selected", String(on));
    $(tab).setAttribute("tabindex", on ? "0" : "-1");
    $(view).hidden = !on;
  }
  if (which === "process" && page.dashboard) {
    page.dashboard.markReset(); // Plotly sizes a chart drawn while hidden at zero: draw again
    scheduleFrame();
  }
  page.alarms?.render();
}

function wire() {
  $("new-run").addEventListener("submit", (/** @type {Event} */ ev) => {
    ev.preventDefault();
    create(true);
  });
  $("create").addEventListener("click", () => create(false));
  $("scenario").addEventListener("change", describeScenario);
  $("new-run").addEventListener("change", saveForm);
  const syncMode = () => {
    const group = /** @type {HTMLInputElement} */ (document.querySelector('input[name="mode"]:checked')).value === "group";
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
  $("toggle").addEventListener("click", () => control($("toggle").dataset.action));
  for (const b of document.querySelectorAll(".side button[data-action]")) {
    if (b.id === "toggle") continue;
    b.addEventListener("click", () => control(/** @type {HTMLElement} */ (b).dataset.action || ""));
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
  $("tab-process").addEventListener("click", () => showTab("process"));
  $("tab-alarms").addEventListener("click", () => showTab("alarms"));
  for (const t of ["tab-process", "tab-alarms"]) {
    $(t).addEventListener("keydown", (/** @type {KeyboardEvent} */ ev) => {
      if (ev.key !== "ArrowRight" && ev.key !== "ArrowLeft") return;
      const next = t === "tab-process" ? "alarms" : "process";
      showTab(next);
      $(`tab-${next}`).focus();
    });
  }
  setInterval(() => { // the measured pace and the "last data" times age even without messages
    if (page.runs.length) renderHeader();
  }, 1000);
}

async function main() {
  initToken();
  if (!(/** @type {any} */ (window).Plotly)) {
    showError($("new-run-error"), { message: "plotly.js did not load from /vendor/plotly.min.js" }, "Charts unavailable");
  }
  try {
    await loadConsole();
  } catch (exc) {
    showError($("new-run-error"), exc, "The service's constants (/api/console) could not be read");
    return;
  }
  const algo = $("algorithm");
  const own = document.createElement("option");
  own.value = "";
  own.textContent = "the scenario's";
  algo.replaceChildren(own, ...consts().algorithms.map((a) => {
    const o = document.createElement("option");
    o.value = a.value;
    o.textContent = a.text;
    return o;
  }));
  page.alarms = new AlarmPanel({
    runLabel,
    watched: () => new Set(page.runs.map((r) => r.id)),
    showAlarms: () => showTab("alarms"),
  });
  restoreForm();
  wire();
  updateControls();
  page.alarms.start();
  page.alarms.render();
  await loadScenarios();
  refreshWatchList();
  renderHeader();
  const q = new URLSearchParams(location.search);
  if (q.get("group")) await openView("group", Number(q.get("group")), $("watch-error"));
  else if (q.get("run")) await openView("run", Number(q.get("run")), $("watch-error"));
  document.body.dataset.ready = "true";
}

/** @param {number[]} xs @param {number} q */
function quantile(xs, q) {
  if (!xs.length) return null;
  const s = [...xs].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.floor(q * s.length))];
}

/** @type {any} */ (window).idoptPage = Object.freeze({
  /** A read-only summary for tests and for curious operators (frontend/README.md). */
  state() {
    const beliefPoints = page.dashboard ? page.dashboard.beliefPoints() : {};
    /** @type {Record<number, number | null>} */
    const lastSeq = {};
    for (const rv of page.runs) lastSeq[rv.id] = rv.stream ? rv.stream.lastSeq : null;
    const toggle = $("toggle");
    return {
      view: page.view ? { ...page.view } : null,
      runs: page.runs.map((rv) => ({
        id: rv.id, algorithm: rv.run.algorithm, status: rv.run.status, records: rv.records.length, pace: rv.run.pace,
        identified: rv.records.length ? rv.records[rv.records.length - 1].identified : null,
        lastSeq: rv.stream ? rv.stream.lastSeq : null, connection: rv.stream ? rv.stream.state : "idle",
        snapshots: rv.stream ? rv.stream.snapshots : 0, reconnects: rv.stream ? rv.stream.reconnects : 0,
      })),
      beliefPoints,
      beliefPlotted: page.dashboard ? page.dashboard.beliefPlotted() : {},
      charts: page.dashboard ? page.dashboard.status() : [],
      lastSeq,
      connection: aggregateConnection().state,
      stale: page.stale,
      controls: { toggle: toggle.disabled ? null : toggle.dataset.action,
        step: !$("toggle").closest(".side").querySelector('[data-action="step"]').disabled,
        stop: !$("toggle").closest(".side").querySelector('[data-action="stop"]').disabled },
      alarms: page.alarms ? page.alarms.state() : null,
      renders: page.renders,
    };
  },
  /** Commit-to-screen figures of the cycles drawn so far (milliseconds; for benchmarks/page.py). */
  timings() {
    const done = page.timings.filter((t) => t.committed !== null && t.painted !== null);
    const c2s = done.map((t) => /** @type {number} */ (t.painted) - /** @type {number} */ (t.committed));
    const c2r = done.map((t) => t.received - /** @type {number} */ (t.committed));
    return { n: done.length, commitToScreen: { p50: quantile(c2s, 0.5), p95: quantile(c2s, 0.95), max: quantile(c2s, 1) },
      commitToReceipt: { p50: quantile(c2r, 0.5), p95: quantile(c2r, 0.95) }, pending: page.pending.length };
  },
});

main();
