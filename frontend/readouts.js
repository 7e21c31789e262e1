// @ts-check
// Numeric readouts: the watched run's (or each run's of a group) current figures as numbers, or
// those of the cycle under the mouse in a chart (every cycle's full record, also when the charts
// draw a long run decimated).

import { algorithm } from "./consts.js";
import { algoStyle } from "./charts.js";
import { icon } from "./icons.js";

/** @typedef {import("./charts.js").RunView} RunView */
/** @typedef {import("./types/cycle").CycleRecord} CycleRecord */

const num = (/** @type {unknown} */ v) => (typeof v === "number" && Number.isFinite(v) ? v : null);

/** A number for an operator: 4 significant digits, no exponent for ordinary magnitudes.
 * @param {number | null | undefined} v */
export function fmt(v) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "—";
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return v.toExponential(3);
  return Number(v.toPrecision(4)).toString();
}

/**
 * What the run identifies and how sure it is, in words: a belief policy by its belief, the baseline
 * by its least total modifier (it does not use the belief).
 * @param {RunView} rv @param {CycleRecord | undefined} rec
 */
export function identifiedText(rv, rec) {
  if (!rec) return "—";
  if (rec.plant_state === "shutdown") return "— (plant shut down)";
  if (!rec.identified) return "none";
  if (!algorithm(rv.run.algorithm).uses_belief) {
    const policy = /** @type {any} */ (rec.policy);
    const tm = policy && policy.total_modifier ? num(policy.total_modifier[rec.identified]) : null;
    return `${rec.identified} (least total modifier${tm !== null ? ` ${fmt(tm)}` : ""})`;
  }
  const p = rec.belief ? num(rec.belief[rec.identified]) : null;
  return `${rec.identified}${p !== null ? ` (belief ${p.toFixed(2)})` : ""}`;
}

/** @param {string} tag @param {string} [cls] @param {string} [text] */
function el(tag, cls, text) {
  const n = document.createElement(tag);
  if (cls) n.className = cls;
  if (text !== undefined) n.textContent = text;
  return n;
}

/**
 * Draw the readout table.
 * @param {HTMLElement} container
 * @param {RunView[]} runs
 * @param {number | null} hoverCycle  the cycle under the mouse, or null for the newest
 */
export function renderReadouts(container, runs, hoverCycle) {
  if (!runs.length) {
    container.replaceChildren();
    return;
  }
  const first = runs[0];
  const info = first.info;
  const box = el("div", "ro-tiles");
  box.dataset.testid = "readout-table";
  const at = hoverCycle !== null ? `cycle ${hoverCycle} (under the mouse)` : "newest cycle";
  box.append(el("p", "ro-caption", `Readouts, ${at}`));
  /** @type {(CycleRecord | undefined)[]} */
  const recs = runs.map((rv) => (hoverCycle !== null ? rv.records[hoverCycle - 1] : rv.records[rv.records.length - 1]));
  const many = runs.length > 1;
  /** @param {string} label @param {string} unit @param {string} field @param {(rv: RunView, r: CycleRecord | undefined) => {text: string, bad?: boolean}} value */
  const row = (label, unit, field, value) => {
    const tile = el("div", "ro-tile");
    tile.dataset.field = field;
    const head = el("div", "ro-k", label);
    if (unit) head.append(" ", el("span", "unit", `(${unit})`));
    tile.append(head);
    runs.forEach((rv, i) => {
      const v = value(rv, recs[i]);
      const line = el("div", `ro-v${v.bad ? " violated" : ""}`);
      if (many) line.append(el("span", "ro-who", `${algoStyle(rv.run.algorithm).label} `));
      if (v.bad) {
        line.append(icon("warning"), " ");
        line.dataset.violated = "true";
      }
      line.append(v.text);
      tile.append(line);
    });
    box.append(tile);
  };
  row("cycle", "", "cycle", (rv, r) => ({ text: r ? `${r.cycle} / ${rv.run.horizon}` : "—" }));
  row("identified", "", "identified", (rv, r) => ({ text: identifiedText(rv, r) }));
  if (!first.run.advisory) row("true state (simulated)", "", "true_state", (_, r) => ({ text: r && r.true_state ? r.true_state.replaceAll("->", "→") : "—" }));
  for (const u of info.inputs) {
    row(`${u.name} applied`, u.unit, `u_applied.${u.name}`, (_, r) => ({ text: fmt(r ? num(r.u_applied[u.name]) : null) }));
    row(`${u.name} recommended next`, u.unit, `u_next.${u.name}`, (_, r) => ({ text: fmt(r && r.plant_state !== "shutdown" ? num(r.u_next[u.name]) : null) }));
  }
  for (const c of info.constraints) {
    const one = (c.lower != null) !== (c.upper != null);
    const name = one ? c.name.replace(/_(min|max|lower|upper)$/, "") : c.name;
    row(name, c.unit, `constraint.${c.name}`, (_, r) => {
      const m = r && r.plant_state !== "shutdown" ? num(r.constraint_margins[c.name]) : null;
      if (m === null) return { text: "—" };
      const value = one ? (c.lower != null ? c.lower + m : c.upper - m) : m;
      return { text: `${fmt(value)} (margin ${m >= 0 ? "+" : ""}${fmt(m)})`, bad: m < 0 };
    });
  }
  if (info.production_unit) {
    row("production", info.production_unit, "production", (_, r) => ({ text: fmt(r ? num(r.production) : null) }));
  }
  row("φ, cost", info.objective_unit, "phi", (_, r) => ({ text: fmt(r ? num(r.phi) : null) }));
  row("economic gap (true φ − optimum)", info.objective_unit, "economic_gap", (_, r) => ({ text: fmt(r ? num(r.economic_gap) : null) }));
  if (runs.length > 1 || first.run.group_id != null) {
    row("φ − baseline's φ", info.objective_unit, "phi_vs_baseline", (_, r) => ({ text: fmt(r ? num(r.phi_vs_baseline) : null) }));
  }
  row("pace (set)", "cycles/s", "pace", (rv) => ({ text: rv.run.pace == null ? "as fast as possible" : fmt(rv.run.pace) }));
  container.replaceChildren(box);
}
