// @ts-check
// Live Plotly charts of one run, or of a comparison group (three runs on the same axes).
//
// Each chart is drawn once with Plotly.newPlot. New cycles are appended to the trace arrays Plotly
// holds (decimated incrementally: every stride-th cycle and the newest; the stride doubles when a
// trace would pass DRAW_LIMIT points, the only time the arrays are rebuilt). Every Plotly data
// update through redraw, extendTraces, restyle or react is a full replot (axes, legend, margins,
// modebar); Plotly.animate without a transition and without a redraw only recomputes the defaults
// and calc and redraws the traces, a third of that. So a cycle is drawn by animate while the new
// points fall inside the axes' ranges (the axes are given headroom for that), and by a full
// replot only when the figure around the traces changes: a point outside an autoranged axis, a
// legend entry appearing (see Chart.update). Only charts on screen
// are drawn, in rounds (every chart with something new, within a frame budget, a full replot in a
// frame of its own) paced so that drawing takes at most MIN_SHARE of the main thread. Every
// layout has a constant uirevision, so the operator's zoom and pan survive. Overlays (true state,
// shutdowns, repairs) come from the records.
//
// A chart is a list of "series": a Plotly trace plus how to get its points from a run's records.
// A series remembers how many records it has drawn; appending draws the rest.

import { algorithm } from "./consts.js";

/** @typedef {import("./types/cycle").CycleRecord} CycleRecord */
/** @typedef {import("./types/api").RunOut} RunOut */
/** @typedef {import("./types/api").CaseInfo} CaseInfo */
/**
 * A watched run as the charts read it.
 * @typedef {object} RunView
 * @property {number} id
 * @property {RunOut} run
 * @property {CaseInfo} info
 * @property {CycleRecord[]} records
 * @property {number[]} cumProduction
 */

const P = () => /** @type {any} */ (window).Plotly;

// ISA-101: muted colours for normal data; distinct in lightness too, so that they read in greyscale.
// Saturated colour is kept for alarms (a constraint violation is drawn in the critical red).
export const MUTED = {
  ink: "#111111", dark: "#3a3a3a", grey: "#7a7a7a", light: "#b5b5b5",
  blue: "#2f4f6f", steel: "#5e7d9a", sky: "#8da9c4", tan: "#9c8a66", sand: "#c4b48f", plum: "#4f4563",
};
export const VIOLATION = "#c8102e";
const GENERIC_MODEL_COLOURS = ["#8da9c4", "#5e7d9a", "#34506b", "#c4b48f", "#8c7b5c", "#5c4f38", "#b5b5b5",
  "#7a7a7a", "#4a4a4a"];
/** @type {Record<string, string>} */
const SUBSEA_MODEL_COLOURS = { H: "#a9bfd3", D1: "#9c8a66", D2: "#4f4563" };
const SYMBOLS = ["circle", "square", "diamond", "triangle-up", "x", "triangle-down", "star", "cross", "hexagon"];
/** @type {Record<string, {label: string, colour: string, symbol: string, dash: string}>} */
export const ALGORITHMS = {
  baseline: { label: "baseline", colour: "#3a3a3a", symbol: "circle", dash: "dot" },
  ecm: { label: "ECM", colour: "#2f5f8f", symbol: "square", dash: "solid" },
  jsdr: { label: "JSDR", colour: "#8a6a2a", symbol: "diamond", dash: "dash" },
};
const CYCLE_AXIS = "SS cycle (steady-state period, count)";
const PLOT_CONFIG = {
  displaylogo: false, responsive: true, scrollZoom: false, displayModeBar: "hover",
  modeBarButtonsToRemove: ["lasso2d", "select2d", "toImage"],
};
/** Above this many points a trace is drawn decimated (every k-th cycle and the last); hover on the
 * chart shows the hovered cycle's full record in the readouts, and the CSV export has every cycle. */
export const DRAW_LIMIT = 400;
/** A chart is redrawn at most every (drawing time of the charts on screen / MIN_SHARE) ms: drawing
 * takes at most this share of the main thread, and a slow machine draws less often, not later. */
const MIN_SHARE = 0.5;
/** A run longer than this many cycles draws its lines without markers, from its first cycle: the
 * x axis spans the run's horizon, so the markers would be a few pixels apart or less, adding
 * nothing to the line, and each is an SVG node that Plotly redraws (half the cost of a chart);
 * decided once per chart, since dropping them later takes a full replot (the legend shows them). */
const MARKER_LIMIT = 80;

/** A series' mode in a run of ``horizon`` cycles: past MARKER_LIMIT its ``longMode``, a line
 * without markers. @param {Series} series @param {number} horizon */
function modeFor(series, horizon) {
  if (horizon <= MARKER_LIMIT) return series.trace.mode;
  return series.longMode || (series.trace.mode === "lines+markers" ? "lines" : series.trace.mode);
}

/** @param {string} algorithm */
export function algoStyle(algorithm) {
  return ALGORITHMS[algorithm] || { label: algorithm, colour: MUTED.grey, symbol: "circle", dash: "solid" };
}

/** @param {string[]} models @returns {Record<string, string>} */
export function modelColours(models) {
  const subsea = models.every((m) => m in SUBSEA_MODEL_COLOURS);
  /** @type {Record<string, string>} */
  const out = {};
  models.forEach((m, i) => {
    out[m] = subsea ? SUBSEA_MODEL_COLOURS[m] : GENERIC_MODEL_COLOURS[i % GENERIC_MODEL_COLOURS.length];
  });
  return out;
}

/** @param {string} hex @param {number} alpha */
function rgba(hex, alpha) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255},${(n >> 8) & 255},${n & 255},${alpha})`;
}

/** Black or white text, whichever reads better on ``hex`` (WCAG relative luminance). @param {string} hex */
export function inkOn(hex) {
  const n = parseInt(hex.slice(1), 16);
  const lin = (/** @type {number} */ c) => {
    const v = c / 255;
    return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4;
  };
  const l = 0.2126 * lin((n >> 16) & 255) + 0.7152 * lin((n >> 8) & 255) + 0.0722 * lin(n & 255);
  return (l + 0.05) / 0.05 >= 1.05 / (l + 0.05) ? "#000000" : "#ffffff";
}

const num = (/** @type {unknown} */ v) => (typeof v === "number" && Number.isFinite(v) ? v : null);
const running = (/** @type {CycleRecord} */ r) => r.plant_state !== "shutdown";
const unitText = (/** @type {string} */ u) => (u && u !== "-" ? u : "–, dimensionless");
const pretty = (/** @type {string} */ state) => String(state).replaceAll("->", "→");
/** P_co_min -> P_co: the quantity a bound constrains. @param {string} name */
const constrainedName = (name) => name.replace(/_(min|max|lower|upper)$/, "");

// ---- series -------------------------------------------------------------------------------------

/**
 * A chart's series: a Plotly trace and how to get its points.
 * @typedef {object} Series
 * @property {Record<string, any>} trace
 * @property {number} drawn  points drawn so far (records read)
 * @property {() => number} available
 * @property {(i: number) => [number, number | null] | null} point
 * @property {boolean} [sparse]  few points (labels): never decimated
 * @property {string} [longMode]  the trace's mode in a run past MARKER_LIMIT cycles (default: no markers)
 * @property {boolean} [tail]  the last point drawn is the newest record's, off the stride
 * @property {() => Record<string, any>} [whole]  an overlay: all its points ({x, y, ...: the
 *   trace's arrays}) from all the records (few points, replaced when they change)
 * @property {string} [key]  the overlay's points as drawn
 */

/** A series over a run's records: y(record) (null: a gap), x(record) (default: its cycle),
 * include(record) (false: no point at all).
 * @param {RunView} run @param {Record<string, any>} trace
 * @param {(r: CycleRecord, i: number) => number | null | undefined} y
 * @param {{x?: (r: CycleRecord) => number, include?: (r: CycleRecord, i: number) => boolean,
 *   sparse?: boolean, longMode?: string}} [opts]
 * @returns {Series} */
function recordSeries(run, trace, y, opts = {}) {
  return {
    trace, drawn: 0, sparse: opts.sparse, longMode: opts.longMode,
    available: () => run.records.length,
    point(i) {
      const r = run.records[i];
      if (!r || (opts.include && !opts.include(r, i))) return null;
      const v = y(r, i);
      return [opts.x ? opts.x(r) : r.cycle, v === undefined ? null : v];
    },
  };
}

/** phi of a run minus phi of the group's baseline at the same cycle (both must have got there).
 * @param {RunView} run @param {RunView} base @param {Record<string, any>} trace @returns {Series} */
function diffSeries(run, base, trace) {
  return {
    trace, drawn: 0,
    available: () => Math.min(run.records.length, base.records.length),
    point(i) {
      const r = run.records[i], b = base.records[i];
      const a = num(r.phi), c = num(b.phi);
      return [r.cycle, a !== null && c !== null ? a - c : null];
    },
  };
}

/** An overlay drawn from all of a run's records at once (bands, lines): a trace, not layout shapes,
 * so that a change is data (Plotly lays out shapes and their labels anew at every redraw).
 * @param {RunView} run @param {Record<string, any>} trace
 * @param {() => Record<string, any>} whole @returns {Series} */
function overlaySeries(run, trace, whole) {
  return { trace, drawn: 0, available: () => run.records.length, point: () => null, whole, key: "" };
}

/** A fixed line (x[i], y[i]): a reference drawn as a trace rather than a shape, so that its axis
 * always holds data (Plotly draws an axis holding none at NaN positions, beside axes that do).
 * @param {Record<string, any>} trace @param {number[]} x @param {number[]} y @returns {Series} */
function fixedSeries(trace, x, y) {
  return { trace, drawn: x.length, available: () => x.length, point: (i) => [x[i], y[i]] };
}

/** Append the points of records ``series.drawn``..``to`` to ``x``, ``y`` (the arrays Plotly holds):
 * every ``stride``-th record and always the newest. The newest, when off the stride, is a "tail"
 * point, replaced by the next append.
 * Returns the index of the first point it wrote (the points from there on are new).
 * @param {Series} series @param {number[]} x @param {(number | null)[]} y @param {number} to @param {number} stride */
function appendPoints(series, x, y, to, stride) {
  const k = series.sparse ? 1 : stride;
  if (series.tail) {
    x.pop();
    y.pop();
    series.tail = false;
  }
  const first = x.length;
  for (let i = series.drawn; i < to; i += 1) {
    const onStride = i % k === 0;
    if (!onStride && i !== to - 1) continue;
    const p = series.point(i);
    if (p) {
      x.push(p[0]);
      y.push(p[1]);
      series.tail = !onStride;
    }
  }
  series.drawn = to;
  return first;
}

// ---- layout helpers -------------------------------------------------------------------------------

/** @param {string} title @param {number} height @param {number} horizon @returns {Record<string, any>} */
function baseLayout(title, height, horizon) {
  return {
    uirevision: "operator", // constant: user zoom/pan are kept across react and extendTraces
    height,
    autosize: true,
    margin: { l: 74, r: 16, t: 34, b: 44 },
    title: { text: title, x: 0.01, xanchor: "left", font: { size: 14 } },
    font: { family: "system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif", size: 12, color: "#111111" },
    paper_bgcolor: "#e8e8e8",
    plot_bgcolor: "#f2f2f2",
    hovermode: "closest",
    showlegend: true,
    legend: { orientation: "h", x: 0, y: -0.2, yanchor: "top", font: { size: 11 }, tracegroupgap: 2 },
    xaxis: {
      title: { text: CYCLE_AXIS, standoff: 6 }, range: [0.5, horizon + 1.5], autorange: false,
      gridcolor: "#d2d2d2", zeroline: false, linecolor: "#444", ticks: "outside", mirror: true, showline: true,
      ticklabeloverflow: "allow", // "hide past div" measures every tick label at every redraw
    },
    shapes: [],
    annotations: [],
  };
}

/** @param {string} title @param {number[]} domain @param {Record<string, any>} [extra] */
function yAxis(title, domain, extra = {}) {
  return {
    title: { text: title, standoff: 4 }, domain, gridcolor: "#d2d2d2", zeroline: false, linecolor: "#444",
    ticks: "outside", mirror: true, showline: true, automargin: true, exponentformat: "e", ticklabeloverflow: "allow",
    ...extra,
  };
}

/** Stacked subplots (rows) sharing the x axis: [domain of row 0 (top), ...]. @param {number} n @param {number} [gap] */
function rowDomains(n, gap = 0.1) {
  const h = (1 - gap * (n - 1)) / n;
  return Array.from({ length: n }, (_, i) => {
    const top = 1 - i * (h + gap);
    return [Math.max(0, top - h), top];
  });
}

/** The shared x axis sits under the bottom row; the legend under it. @param {Record<string, any>} layout @param {number} rows */
function finishRows(layout, rows) {
  layout.xaxis.anchor = axisRef(rows - 1);
  layout.legend.y = -0.08 - 40 / layout.height;
}

const axisKey = (/** @type {number} */ i) => (i === 0 ? "yaxis" : `yaxis${i + 1}`);
const axisRef = (/** @type {number} */ i) => (i === 0 ? "y" : `y${i + 1}`);

/**
 * Runs of consecutive records with one value of ``key(record)`` (null: no segment).
 * @param {CycleRecord[]} records @param {(r: CycleRecord) => string | null} key
 * @returns {{value: string, from: number, to: number}[]}
 */
export function segments(records, key) {
  /** @type {{value: string, from: number, to: number}[]} */
  const out = [];
  for (const r of records) {
    const v = key(r);
    const last = out[out.length - 1];
    if (v === null) continue;
    if (last && last.value === v && last.to === r.cycle - 1) last.to = r.cycle;
    else out.push({ value: v, from: r.cycle, to: r.cycle });
  }
  return out;
}

/** The states a run's plant can be in (its schedule's, in order), for the band's traces.
 * @param {RunView} run @returns {string[]} */
function plantStates(run) {
  const states = [];
  for (const s of /** @type {{state: string}[]} */ (run.info.schedule || [])) if (!states.includes(s.state)) states.push(s.state);
  for (const r of run.records) if (r.true_state && !states.includes(r.true_state)) states.push(r.true_state);
  return states;
}

/** The plant's true state as a band above the belief stack: one thick line per state through the
 * cycles the records say the plant was in it (``true_state`` of each record, so a repair shows a
 * renewed plant), and one text trace labelling each stretch where it begins (per-point text on the
 * bands would make Plotly lay out a text node for every cycle at every redraw). Traces, not shapes:
 * a new cycle extends them.
 * @param {RunView} run @param {Record<string, string>} colours @param {string[]} states @returns {Series[]} */
function trueStateSeries(run, colours, states) {
  const colourOf = (/** @type {string} */ state) => {
    const parts = state.split("->");
    return { colour: colours[parts[parts.length - 1]] || MUTED.grey, blend: parts.length > 1 };
  };
  const stateOf = (/** @type {CycleRecord | undefined} */ r) => (r && running(r) && r.true_state) || null;
  const bands = states.map((state) => {
    const { colour, blend } = colourOf(state);
    return recordSeries(run, {
      type: "scatter", mode: "lines", name: `true state ${pretty(state)}`, showlegend: false,
      line: { color: blend ? rgba(colour, 0.45) : colour, width: 13 }, connectgaps: false,
      hovertemplate: `true state: ${pretty(state)}<extra>cycle %{x}</extra>`,
      meta: { band: state },
    }, (r) => (stateOf(r) === state ? TRUE_STATE_Y : null));
  });
  const labels = overlaySeries(run, {
    type: "scatter", mode: "text", name: "true state labels", showlegend: false, textposition: "middle right",
    hoverinfo: "skip", textfont: { size: 10 }, meta: { overlay: "true-state-labels" },
  }, () => {
    /** @type {Record<string, any[]>} */
    const w = { x: [], y: [], text: [], "textfont.color": [] };
    run.records.forEach((r, i) => {
      const state = stateOf(r);
      if (!state || state === stateOf(run.records[i - 1])) return;
      const { colour, blend } = colourOf(state);
      w.x.push(r.cycle);
      w.y.push(TRUE_STATE_Y);
      w.text.push(pretty(state));
      w["textfont.color"].push(blend ? "#000000" : inkOn(colour));
    });
    const { "textfont.color": color, ...rest } = w;
    return { ...rest, textfont: { size: 10, color } };
  });
  return [...bands, labels];
}

/** The cycles at which the unit was replaced (the record's ``plant_cycle`` restarted at 1).
 * @param {RunView} run @returns {number[]} */
function repairCycles(run) {
  const out = [];
  for (let i = 1; i < run.records.length; i += 1) {
    const r = run.records[i];
    if (r.plant_cycle === 1 && run.records[i - 1].plant_cycle !== 1) out.push(r.cycle);
  }
  return out;
}

/** The stretches of cycles the plant was shut down (from the records). @param {RunView} run */
const shutdownStretches = (run) => segments(run.records, (r) => (r.plant_state === "shutdown" ? "shutdown" : null));

const SHUTDOWN_FILL = "rgba(60,60,60,0.18)";

/** The belief chart's overlays from the records, as traces over its fixed y range [0, top]: grey
 * bands where the plant was shut down, a dashed line where the unit was replaced. Named in the
 * legend (once there is one), no label per band or line: each label is text Plotly lays out at
 * every redraw.
 * @param {RunView} run @param {number} top @param {boolean} legend @returns {Series[]} */
function overlayTraces(run, top, legend) {
  return [overlaySeries(run, {
    type: "scatter", mode: "lines", name: "plant shut down", fill: "toself", fillcolor: SHUTDOWN_FILL,
    line: { width: 0, color: SHUTDOWN_FILL }, showlegend: legend, legendrank: 2000, hoverinfo: "skip",
    meta: { overlay: "shutdown" },
  }, () => {
    /** @type {(number | null)[]} */
    const x = [];
    /** @type {(number | null)[]} */
    const y = [];
    for (const seg of shutdownStretches(run)) {
      const a = seg.from - 0.5, b = seg.to + 0.5;
      x.push(a, a, b, b, a, null);
      y.push(0, top, top, 0, 0, null);
    }
    return { x, y, showlegend: legend && x.length > 0 };
  }), overlaySeries(run, {
    type: "scatter", mode: "lines", name: "unit replaced", line: { color: "#000", width: 1.6, dash: "dash" },
    showlegend: legend, legendrank: 2001, hoverinfo: "skip", meta: { overlay: "unit-replaced" },
  }, () => {
    /** @type {(number | null)[]} */
    const x = [];
    /** @type {(number | null)[]} */
    const y = [];
    for (const c of repairCycles(run)) {
      x.push(c - 0.5, c - 0.5, null);
      y.push(0, top, null);
    }
    return { x, y, showlegend: legend && x.length > 0 };
  })];
}

/** Grey bands over the cycles the plant was shut down, for charts with several y axes (paper
 * coordinates): shapes without labels and not in the legend (while a shape is in the legend,
 * Plotly replots the whole figure at every change of the shapes; without, it redraws the
 * shapes alone). The legend names them by shutdownLegend.
 * @param {RunView} run */
function shutdownShapes(run) {
  return shutdownStretches(run).map((seg) => ({
    type: "rect", xref: "x", yref: "paper", x0: seg.from - 0.5, x1: seg.to + 0.5, y0: 0, y1: 1,
    fillcolor: SHUTDOWN_FILL, line: { width: 0 }, layer: "below", name: "plant shut down",
  }));
}

/** The legend's entry for shutdownShapes: a trace with no point, in the legend once the plant
 * has been shut down. @param {RunView} run @returns {Series} */
function shutdownLegend(run) {
  return overlaySeries(run, {
    type: "scatter", mode: "lines", name: "plant shut down", fill: "toself", fillcolor: SHUTDOWN_FILL,
    line: { width: 0, color: SHUTDOWN_FILL }, legendrank: 2000, hoverinfo: "skip", meta: { overlay: "shutdown-legend" },
  }, () => ({ x: [null], y: [null], showlegend: shutdownStretches(run).length > 0 }));
}

/** @param {number} y @param {string} yref @param {string} text @param {string} [dash] */
function hline(y, yref, text, dash = "dash") {
  return {
    type: "line", xref: "paper", x0: 0, x1: 1, yref, y0: y, y1: y, layer: "above",
    line: { color: "#000", width: 1.5, dash },
    label: text ? { text, font: { size: 11 }, textposition: "start", yanchor: "bottom" } : undefined,
  };
}

/** A readable label on a limit line (right end, on a light ground). @param {number} y @param {string} yref @param {string} text */
function limitNote(y, yref, text) {
  return {
    xref: "paper", x: 1, xanchor: "right", yref, y, yanchor: "bottom", text, showarrow: false,
    font: { size: 11, color: "#000" }, bgcolor: "rgba(242,242,242,0.9)", bordercolor: "#000", borderwidth: 1,
    borderpad: 2,
  };
}

// ---- a chart ---------------------------------------------------------------------------------------

/** Plotly's toolbar is reached with the mouse; its buttons are no tab stops (the keyboard user has
 * the page's own export and the charts' readouts). @param {HTMLElement} el */
function untabModebar(el) {
  for (const a of el.querySelectorAll(".modebar-btn")) a.setAttribute("tabindex", "-1");
}

/** @typedef {(lo: number, hi: number, last: number) => number[]} Headroom  values an axis must include */

/** Room above and below the data on an autoranged y axis, as a share of the data's span: the
 * next cycles mostly fall inside the range, and draw without a full replot (see Chart.update). */
const HEADROOM = 0.08;

/** Set each autoranged y axis of ``layout`` to include HEADROOM of its data's span below and
 * above the data of ``traces`` (Plotly's autorangeoptions.include), or what ``headroom[axis
 * key](lo, hi, last x)`` says, for the axis's data from lo to hi up to cycle ``last x``.
 * @param {Record<string, any>} layout @param {Record<string, any>[]} traces
 * @param {Record<string, Headroom>} headroom */
function withHeadroom(layout, traces, headroom) {
  /** @type {Record<string, number[]>} axis key -> [lo, hi, last x] */
  const span = {};
  for (const t of traces) {
    const key = `yaxis${(t.yaxis || "y").slice(1)}`;
    if (!t.y || layout[key]?.autorange === false) continue;
    t.y.forEach((/** @type {unknown} */ v, /** @type {number} */ j) => {
      if (typeof v !== "number" || !Number.isFinite(v)) return;
      const r = span[key] || (span[key] = [v, v, -Infinity]);
      if (v < r[0]) r[0] = v;
      if (v > r[1]) r[1] = v;
      if (t.x[j] > r[2]) r[2] = t.x[j];
    });
  }
  for (const [key, [lo, hi, last]] of Object.entries(span)) {
    const d = hi - lo || Math.abs(hi) || 1;
    const ax = layout[key] || (layout[key] = {});
    const include = headroom[key] ? headroom[key](lo, hi, last) : [lo - HEADROOM * d, hi + HEADROOM * d];
    ax.autorangeoptions = { ...ax.autorangeoptions, include };
  }
}

/** Draw the traces' new data without a full replot: Plotly.animate with no transition and no
 * redraw runs the defaults and calc of the figure and redraws the traces' SVG, not the axes,
 * legend, margins or modebar (the axes keep their ranges: Chart.update replots when a point
 * falls outside). Plotly draws in the microtasks after this call; the promise settles once it
 * has (its "plotly_transitioning" event comes just before the traces are drawn, in the same
 * microtask), or when Plotly drops the frame.
 * @param {any} gd @returns {Promise<void>} */
function animate(gd) {
  return new Promise((resolve) => {
    const done = () => {
      gd.removeListener("plotly_transitioning", drawing);
      resolve();
    };
    const drawing = () => queueMicrotask(done);
    gd.on("plotly_transitioning", drawing);
    const traces = gd.data.map((/** @type {unknown} */ _, /** @type {number} */ i) => i);
    P().animate(gd, { data: traces.map(() => ({})), traces }, ANIMATE).catch(done);
  });
}

/** No transition, no full redraw after it, and this frame replaces any queued one. */
const ANIMATE = { transition: { duration: 0 }, frame: { duration: 0, redraw: false }, mode: "immediate" };

class Chart {
  /**
   * @param {HTMLElement} el
   * @param {Record<string, any>} layout  the constant part; shapes = layout.shapes + dynamicShapes()
   * @param {Series[]} series
   * @param {number} horizon  the run's cycles (the x axis spans them; see MARKER_LIMIT)
   * @param {() => Record<string, any>[]} [dynamicShapes]
   * @param {(cycle: number | null) => void} [onHover]
   */
  constructor(el, layout, series, horizon, dynamicShapes = () => [], onHover = undefined) {
    this.el = /** @type {any} */ (el);
    this.layout = layout;
    this.series = series;
    this.horizon = horizon;
    this.dynamicShapes = dynamicShapes;
    this.onHover = onHover;
    this.shapesKey = "";
    this.needsReset = true;
    this.created = false;
    /** the points are in Plotly's arrays, and need a full replot (left for a frame of its own) */
    this.fullDue = false;
    this.stride = 1;
    /** @type {(() => string) | null} the title, as of the records (read at every rebuild) */
    this.title = null;
    /** @type {Record<string, Headroom>} a y axis's room other than HEADROOM (by layout key) */
    this.headroom = {};
  }

  /** Something to draw: new records, a reset or a full replot left for a frame of its own. */
  dirty() {
    return this.needsReset || !this.created || this.fullDue || this.series.some((s) => s.available() !== s.drawn);
  }

  /** The stride that keeps every trace at most DRAW_LIMIT points: a power of two, so that a
   * longer run only ever doubles it (and the decimated points stay a subset). */
  _stride() {
    const n = Math.max(0, ...this.series.map((s) => s.available()));
    let k = 1;
    while (n > k * DRAW_LIMIT) k *= 2;
    return k;
  }

  /** The whole figure from the records (first draw, a snapshot, records replaced, a new stride).
   * Returns null when drawn, or a promise settled when Plotly has drawn (see animate).
   * @param {boolean} [replot]  a full replot is due in any case (Chart.update left one)
   * @returns {Promise<void> | null} */
  _rebuild(replot = false) {
    const stride = this._stride();
    /** @type {Record<string, any>[]} */
    const traces = this.series.map((s) => {
      if (s.whole) {
        const w = s.whole();
        s.drawn = s.available();
        s.key = JSON.stringify(w);
        return { ...s.trace, ...w };
      }
      /** @type {number[]} */
      const x = [];
      /** @type {(number | null)[]} */
      const y = [];
      s.drawn = 0;
      s.tail = false;
      appendPoints(s, x, y, s.available(), stride);
      return { ...s.trace, mode: modeFor(s, this.horizon), x, y };
    });
    const dyn = this.dynamicShapes();
    const shapesKept = JSON.stringify(dyn) === this.shapesKey;
    this.shapesKey = JSON.stringify(dyn);
    const layout = structuredClone(this.layout);
    layout.shapes = [...layout.shapes, ...dyn];
    if (this.title) layout.title.text = this.title();
    this.stride = stride;
    withHeadroom(layout, traces, this.headroom);
    if (!this.created) {
      P().newPlot(this.el, traces, layout, PLOT_CONFIG);
      this.created = true;
      if (this.onHover) {
        const hover = this.onHover;
        this.el.on("plotly_hover", (/** @type {any} */ ev) => hover(ev.points && ev.points[0] ? ev.points[0].x : null));
        this.el.on("plotly_unhover", () => hover(null));
      }
      this.el.on("plotly_afterplot", () => untabModebar(this.el));
      untabModebar(this.el);
    } else if (!this.needsReset && this.el.data?.length === traces.length) {
      // A new stride (or records replaced): the same figure with other points. The arrays Plotly
      // holds are replaced (react would diff the whole figure first), and drawn by animate when
      // nothing around the traces changes (a new stride: a subset of the points, within the
      // ranges), else by a full replot.
      const data = this.el.data;
      const same = !replot && shapesKept && layout.title.text === this.el.layout.title.text
        && traces.every((t, i) => t.mode === data[i].mode && t.showlegend === data[i].showlegend);
      traces.forEach((t, i) => Object.assign(data[i], t));
      this.needsReset = false;
      if (same && !data.some((/** @type {Record<string, any>} */ t) => this._outside(t, 0))) return animate(this.el);
      this.el.layout.shapes = layout.shapes;
      this.el.layout.title.text = layout.title.text;
      withHeadroom(this.el.layout, this.el.data, this.headroom);
      P().redraw(this.el);
    } else {
      P().react(this.el, traces, layout, PLOT_CONFIG);
    }
    this.needsReset = false;
    return null;
  }

  /** Draw what is new: the new points appended to the arrays Plotly holds, then drawn either by
   * Plotly.animate without a redraw (the traces' SVG only, from new defaults and calc: no axes,
   * legend, margins or modebar, about a third of a full replot) or, when the figure around the
   * traces must change, by Plotly.redraw: a point outside an autoranged axis, an overlay that
   * enters the legend (new shapes are drawn by a
   * relayout of the shapes alone, a millisecond). The whole figure is rebuilt after a reset,
   * replaced records or a new stride. A full replot or rebuild gets a frame of its own: unless
   * ``alone``, it is left for the next call (returns false; the points wait in Plotly's arrays).
   * Returns null when drawn, false when left, or a promise settled when Plotly has drawn
   * (animate draws in the microtasks after this call, in the same task).
   * @param {boolean} [alone]  nothing else has been drawn in this frame
   * @returns {Promise<void> | null | false} */
  update(alone = true) {
    if (!this.dirty()) return null;
    if (this.needsReset || !this.created || this._stride() !== this.stride
      || this.series.some((s) => s.available() < s.drawn) || this.el.data?.length !== this.series.length) {
      if (!alone) return false;
      const due = this.fullDue;
      this.fullDue = false;
      return this._rebuild(due);
    }
    const data = this.el.data;
    let full = this.fullDue;
    this.series.forEach((s, i) => {
      const n = s.available();
      if (n === s.drawn) return;
      if (s.whole) {
        const w = s.whole();
        const key = JSON.stringify(w);
        if (key !== s.key) {
          s.key = key;
          full = full || (w.showlegend !== undefined && w.showlegend !== data[i].showlegend);
          Object.assign(data[i], w);
        }
        s.drawn = n;
        return;
      }
      const first = appendPoints(s, data[i].x, data[i].y, n, this.stride);
      full = full || this._outside(data[i], first);
    });
    const dyn = this.dynamicShapes();
    const key = JSON.stringify(dyn);
    const shapes = key !== this.shapesKey ? [...structuredClone(this.layout.shapes), ...dyn] : null;
    this.shapesKey = key;
    if (full) {
      if (shapes) this.el.layout.shapes = shapes;
      this.fullDue = !alone;
      if (!alone) return false;
      withHeadroom(this.el.layout, data, this.headroom);
      P().redraw(this.el);
      return null;
    }
    if (shapes) P().relayout(this.el, { shapes }); // the shapes alone (none is in the legend)
    return animate(this.el);
  }

  /** A point of ``trace`` from index ``from`` on lies outside the range of an axis Plotly
   * autoranges (an axis the operator zoomed keeps the operator's range).
   * @param {Record<string, any>} trace @param {number} from */
  _outside(trace, from) {
    const fl = this.el._fullLayout;
    const xa = fl[`xaxis${(trace.xaxis || "x").slice(1)}`];
    const ya = fl[`yaxis${(trace.yaxis || "y").slice(1)}`];
    for (const [ax, v] of [[xa, trace.x], [ya, trace.y]]) {
      if (!ax || !ax.autorange || ax.type !== "linear") continue;
      const [a, b] = ax.range;
      const lo = Math.min(a, b), hi = Math.max(a, b);
      for (let j = from; j < v.length; j += 1) {
        if (v[j] !== null && (v[j] < lo || v[j] > hi)) return true;
      }
    }
    return false;
  }

  /** Points in trace i (as Plotly holds them). @param {number} [i] */
  points(i = 0) {
    const d = this.el.data && this.el.data[i];
    return d && d.x ? d.x.length : 0;
  }

  /** Records drawn by series i (what the chart shows, decimated or not). @param {number} [i] */
  drawn(i = 0) {
    return this.series[i] ? this.series[i].drawn : 0;
  }

  destroy() {
    if (this.created) P().purge(this.el);
  }
}

// ---- chart builders --------------------------------------------------------------------------------

/** How the page names a belief the run's policy does not identify by (the baseline's). */
export const MONITOR_ONLY = "monitor only (not used by the baseline)";

/** The run's belief is a monitor only: its records say so (``belief_monitor_only``), or the service's
 * constants say its algorithm does not identify by the belief. @param {RunView} run */
export function monitorOnly(run) {
  const last = run.records[run.records.length - 1];
  if (last && typeof last.belief_monitor_only === "boolean") return last.belief_monitor_only;
  return !algorithm(run.run.algorithm).uses_belief;
}

const TRUE_STATE_Y = 1.16;
const IDENTIFIED_Y = 1.05;

/**
 * @param {HTMLElement} el @param {RunView} run
 * @param {{title: () => string, legend?: boolean, onHover?: (cycle: number | null) => void}} opts
 */
function beliefChart(el, run, { title, legend = true, onHover }) {
  const info = run.info;
  const models = info.models;
  const colours = modelColours(models);
  const monitor = monitorOnly(run) ? ` (${MONITOR_ONLY})` : "";
  /** @type {Series[]} */
  const series = [];
  models.forEach((m) => {
    series.push(recordSeries(run, {
      type: "scatter", mode: "lines", name: m, legendgroup: m, stackgroup: "belief",
      line: { width: 0.6, color: "#222" }, fillcolor: colours[m],
      hovertemplate: `P(${m}) = %{y:.3f}${monitor}<extra>cycle %{x}</extra>`,
    }, (r) => (r.belief ? num(r.belief[m]) ?? 0 : 0)));
  });
  // The identified model: a marker per cycle in a short run, a thick line through the cycles it
  // was identified in a long one (markers a few pixels apart are SVG nodes that add nothing).
  models.forEach((m, j) => {
    series.push(recordSeries(run, {
      type: "scatter", mode: "markers", name: `identified ${m}`, legendgroup: m, showlegend: false,
      marker: { symbol: SYMBOLS[j % SYMBOLS.length], size: 7, color: colours[m], line: { color: "#000", width: 1 } },
      line: { color: colours[m], width: 6 }, connectgaps: false,
      hovertemplate: `identified: ${m}<extra>cycle %{x}</extra>`,
    }, (r) => (r.identified === m ? IDENTIFIED_Y : null), { longMode: "lines" }));
  });
  // A simulated plant knows its true state (each record's true_state); an external one may not.
  const hasTruth = !run.run.advisory;
  if (hasTruth) series.push(...trueStateSeries(run, colours, plantStates(run)));
  const top = hasTruth ? 1.24 : 1.09;
  series.push(...overlayTraces(run, top, legend));
  const layout = baseLayout(title(), 300, run.run.horizon);
  if (layout.title.text.includes("<br>")) layout.margin.t = 50;
  layout.showlegend = legend;
  layout.legend = { orientation: "v", x: 1.01, y: 1, xanchor: "left", font: { size: 11 }, title: { text: "model" },
    tracegroupgap: 2 };
  layout.margin.r = legend ? 70 : 16;
  layout.yaxis = yAxis("belief P(model) (probability, –)", [0, 1], {
    range: [0, top], autorange: false,
    tickvals: [0, 0.25, 0.5, 0.75, 1, IDENTIFIED_Y, ...(hasTruth ? [1.16] : [])],
    ticktext: ["0", "0.25", "0.5", "0.75", "1", "identified", ...(hasTruth ? ["true state"] : [])],
  });
  const chart = new Chart(el, layout, series, run.run.horizon, undefined, onHover);
  chart.title = title;
  return chart;
}

/** @param {HTMLElement} el @param {RunView[]} runs @param {{compare: boolean, onHover?: (c: number | null) => void}} opts */
function inputsChart(el, runs, { compare, onHover }) {
  const first = runs[0];
  const inputs = first.info.inputs;
  const doms = rowDomains(inputs.length, 0.14);
  const rowH = 190;
  const layout = baseLayout(compare ? "Applied inputs of the three algorithms, with the plant optimum"
    : "Inputs: applied, recommended next, plant optimum", inputs.length * rowH + 110, first.run.horizon);
  /** @type {Series[]} */
  const series = [];
  inputs.forEach((inp, k) => {
    layout[axisKey(k)] = yAxis(`${inp.name} (${unitText(inp.unit)})`, doms[k]);
    const yax = axisRef(k);
    const legend = k === 0;
    const u = (field) => (r) => (running(r) && r[field] ? num(r[field][inp.name]) : null);
    if (!compare) {
      const run = first;
      if (run.run.algorithm === "jsdr") {
        const band = (side) => (r) => (running(r) && r.u_band && r.u_band[side] ? num(r.u_band[side][inp.name]) : null);
        series.push(recordSeries(run, {
          type: "scatter", mode: "lines", yaxis: yax, name: "α band lower", showlegend: false, legendgroup: "band",
          line: { width: 0, color: MUTED.sky }, hovertemplate: `α band lower %{y:.4g}<extra>for cycle %{x}</extra>`,
        }, band("lower"), { x: (r) => r.cycle + 1 }));
        series.push(recordSeries(run, {
          type: "scatter", mode: "lines", yaxis: yax, name: "JSDR α band", showlegend: legend, legendgroup: "band",
          fill: "tonexty", fillcolor: rgba(MUTED.sky, 0.45), line: { width: 0, color: MUTED.sky },
          hovertemplate: `α band upper %{y:.4g}<extra>for cycle %{x}</extra>`,
        }, band("upper"), { x: (r) => r.cycle + 1 }));
      }
      series.push(recordSeries(run, {
        type: "scatter", mode: "lines+markers", yaxis: yax, name: "applied", legendgroup: "applied", showlegend: legend,
        line: { color: MUTED.blue, width: 2.2 }, marker: { size: 4, color: MUTED.blue },
        hovertemplate: `applied ${inp.name} = %{y:.4g} ${inp.unit}<extra>cycle %{x}</extra>`,
      }, u("u_applied")));
      series.push(recordSeries(run, {
        type: "scatter", mode: "lines", yaxis: yax, name: "recommended next (u_next)", legendgroup: "next",
        showlegend: legend, line: { color: MUTED.steel, width: 2, dash: "dash" },
        hovertemplate: `recommended ${inp.name} = %{y:.4g} ${inp.unit}<extra>for cycle %{x}</extra>`,
      }, u("u_next"), { x: (r) => r.cycle + 1 }));
    } else {
      for (const run of runs) {
        const st = algoStyle(run.run.algorithm);
        series.push(recordSeries(run, {
          type: "scatter", mode: "lines+markers", yaxis: yax, name: st.label, legendgroup: run.run.algorithm,
          showlegend: legend, line: { color: st.colour, width: 2 },
          marker: { symbol: st.symbol, size: 5, color: st.colour },
          hovertemplate: `${st.label}: ${inp.name} = %{y:.4g} ${inp.unit}<extra>cycle %{x}</extra>`,
        }, u("u_applied")));
      }
    }
    series.push(recordSeries(first, {
      type: "scatter", mode: "lines", yaxis: yax, name: "plant optimum", legendgroup: "optimum", showlegend: legend,
      line: { color: MUTED.ink, width: 2, dash: "dot" },
      hovertemplate: `optimum ${inp.name} = %{y:.4g} ${inp.unit}<extra>cycle %{x}</extra>`,
    }, (r) => (running(r) && r.optimum ? num(r.optimum.u[inp.name]) : null)));
  });
  if (!compare) series.push(shutdownLegend(first));
  finishRows(layout, inputs.length);
  return new Chart(el, layout, series, first.run.horizon, () => (compare ? [] : shutdownShapes(first)), onHover);
}

/** @param {HTMLElement} el @param {RunView[]} runs @param {{compare: boolean, onHover?: (c: number | null) => void}} opts */
function economicsChart(el, runs, { compare, onHover }) {
  const first = runs[0];
  const info = first.info;
  const unit = info.objective_unit;
  const base = runs.find((r) => r.run.algorithm === "baseline");
  const rows = ["phi"];
  if (compare ? Boolean(base) : first.run.group_id != null) rows.push("diff");
  if (info.production_unit) rows.push("production");
  const doms = rowDomains(rows.length, 0.13);
  const layout = baseLayout(compare ? "Economics of the three algorithms" : "Economics",
    rows.length * 195 + 110, first.run.horizon);
  // Room for two-line axis titles and labels such as -0.0015: automargin pushes the margin only
  // past this, and a push is a second full replot (when the range's labels change width).
  layout.margin.l = 104;
  /** @type {Series[]} */
  const series = [];
  rows.forEach((row, k) => {
    const yax = axisRef(k);
    if (row === "phi") {
      layout[axisKey(k)] = yAxis(`φ, cost<br>(${unit})`, doms[k]);
      if (compare) {
        for (const run of runs) {
          const st = algoStyle(run.run.algorithm);
          series.push(recordSeries(run, {
            type: "scatter", mode: "lines+markers", yaxis: yax, name: st.label, legendgroup: run.run.algorithm,
            line: { color: st.colour, width: 2 }, marker: { symbol: st.symbol, size: 5, color: st.colour },
            hovertemplate: `${st.label}: φ = %{y:.5g} ${unit}<extra>cycle %{x}</extra>`,
          }, (r) => num(r.phi)));
        }
      } else {
        series.push(recordSeries(first, {
          type: "scatter", mode: "lines+markers", yaxis: yax, name: "φ (measured)", legendgroup: "phi",
          line: { color: MUTED.blue, width: 2 }, marker: { size: 4, color: MUTED.blue },
          hovertemplate: `φ measured = %{y:.5g} ${unit}<extra>cycle %{x}</extra>`,
        }, (r) => num(r.phi)));
        series.push(recordSeries(first, {
          type: "scatter", mode: "lines", yaxis: yax, name: "φ of the true plant (simulated)", legendgroup: "phitrue",
          line: { color: MUTED.grey, width: 1.5, dash: "dashdot" },
          hovertemplate: `φ true = %{y:.5g} ${unit}<extra>cycle %{x}</extra>`,
        }, (r) => num(r.truth?.phi)));
      }
      series.push(recordSeries(first, {
        type: "scatter", mode: "lines", yaxis: yax, name: "plant optimum φ", legendgroup: "optimum",
        line: { color: MUTED.ink, width: 2, dash: "dot" },
        hovertemplate: `optimum φ = %{y:.5g} ${unit}<extra>cycle %{x}</extra>`,
      }, (r) => num(r.optimum?.phi)));
    } else if (row === "diff") {
      layout[axisKey(k)] = yAxis(`φ − φ of baseline<br>(${unit})`, doms[k]);
      // Before ECM and JSDR have a cycle, the zero line is this axis's only data (see fixedSeries).
      series.push(fixedSeries({
        type: "scatter", mode: "lines", yaxis: yax, name: "no difference", showlegend: false, hoverinfo: "skip",
        line: { color: "#000", width: 1.5, dash: "dash" },
      }, [0.5, first.run.horizon + 1.5], [0, 0]));
      if (compare) {
        for (const run of runs) {
          if (run === base) continue;
          const st = algoStyle(run.run.algorithm);
          series.push(diffSeries(run, base, {
            type: "scatter", mode: "lines+markers", yaxis: yax, name: `${st.label} − baseline`,
            legendgroup: run.run.algorithm, showlegend: false, line: { color: st.colour, width: 2 },
            marker: { symbol: st.symbol, size: 5, color: st.colour },
            hovertemplate: `${st.label} − baseline: %{y:.4g} ${unit}<extra>cycle %{x}</extra>`,
          }));
        }
      } else {
        series.push(recordSeries(first, {
          type: "scatter", mode: "lines+markers", yaxis: yax, name: "φ − baseline's φ", legendgroup: "diff",
          line: { color: MUTED.steel, width: 2 }, marker: { size: 4, color: MUTED.steel, symbol: "square" },
          hovertemplate: `φ − baseline = %{y:.4g} ${unit}<extra>cycle %{x}</extra>`,
        }, (r) => num(r.phi_vs_baseline)));
      }
    } else {
      const pu = info.production_unit;
      layout[axisKey(k)] = yAxis(`cumulative production<br>(${pu} × SS periods)`, doms[k],
        { exponentformat: "SI" });
      for (const run of compare ? runs : [first]) {
        const st = compare ? algoStyle(run.run.algorithm) : { label: "cumulative production", colour: MUTED.dark,
          symbol: "circle" };
        series.push(recordSeries(run, {
          type: "scatter", mode: "lines", yaxis: yax, name: compare ? `${st.label} production` : st.label,
          legendgroup: compare ? run.run.algorithm : "production", showlegend: !compare,
          line: { color: st.colour, width: 2.2 },
          hovertemplate: `${st.label}: %{y:.4s} (${pu} summed)<extra>cycle %{x}</extra>`,
        }, (_, i) => run.cumProduction[i] ?? null));
      }
    }
  });
  if (!compare) series.push(shutdownLegend(first));
  finishRows(layout, rows.length);
  const chart = new Chart(el, layout, series, first.run.horizon, () => (compare ? [] : shutdownShapes(first)), onHover);
  // Cumulative production only grows: the axis reaches what the run would have produced by its
  // horizon at the mean rate so far (the x axis spans the horizon too), replotted when passed.
  const horizon = first.run.horizon;
  if (rows.includes("production")) {
    chart.headroom[axisKey(rows.indexOf("production"))] = (lo, hi, last) => [lo, last > 0 ? hi * Math.max(1, horizon / last) : hi];
  }
  return chart;
}

/** Constraint chart: each constraint's quantity against its limit (P_co against 10 MPa).
 * A one-sided bound: value = lower + margin (or upper − margin); two-sided: the margin itself. */
/** @param {HTMLElement} el @param {RunView[]} runs @param {{compare: boolean, onHover?: (c: number | null) => void}} opts */
function constraintsChart(el, runs, { compare, onHover }) {
  const first = runs[0];
  const cons = first.info.constraints;
  const doms = rowDomains(cons.length, 0.16);
  const layout = baseLayout(compare ? "Constraints of the three algorithms" : "Constraints",
    cons.length * 180 + 110, first.run.horizon);
  /** @type {Series[]} */
  const series = [];
  cons.forEach((c, k) => {
    const yax = axisRef(k);
    const one = (c.lower != null) !== (c.upper != null);
    const name = one ? constrainedName(c.name) : `${c.name} margin`;
    const value = (margins) => (r) => {
      const m = margins(r) ? num(margins(r)[c.name]) : null;
      if (m === null || !running(r)) return null;
      if (!one) return m;
      return c.lower != null ? c.lower + m : c.upper - m;
    };
    layout[axisKey(k)] = yAxis(`${name} (${unitText(c.unit)})`, doms[k]);
    if (one) {
      const limit = c.lower != null ? c.lower : c.upper;
      layout.shapes.push(hline(limit, yax, "", "dash"));
      layout.annotations.push(limitNote(limit, yax, `${c.lower != null ? "minimum" : "maximum"} ${limit} ${c.unit}`));
    } else {
      layout.shapes.push(hline(0, yax, "", "dash"));
      layout.annotations.push(limitNote(0, yax, "limit (margin 0)"));
    }
    const legend = k === 0;
    for (const run of compare ? runs : [first]) {
      const st = compare ? algoStyle(run.run.algorithm) : { label: "measured", colour: MUTED.blue, symbol: "circle" };
      series.push(recordSeries(run, {
        type: "scatter", mode: "lines+markers", yaxis: yax, name: st.label, legendgroup: compare ? run.run.algorithm : "m",
        showlegend: legend, line: { color: st.colour, width: 2 }, marker: { symbol: st.symbol, size: 4, color: st.colour },
        hovertemplate: `${st.label}: ${name} = %{y:.4g} ${c.unit}<extra>cycle %{x}</extra>`,
      }, value((r) => r.constraint_margins)));
      // Abnormal, so in the alarm colour and a shape of its own: the cycles past the limit.
      series.push(recordSeries(run, {
        type: "scatter", mode: "markers", yaxis: yax, name: compare ? `${st.label} past the limit` : "past the limit",
        legendgroup: "violated", showlegend: legend && run === (compare ? runs[0] : first),
        marker: { symbol: "x", size: 9, color: VIOLATION, line: { color: "#000", width: 1 } },
        hovertemplate: `past the limit: ${name} = %{y:.4g} ${c.unit}<extra>cycle %{x}</extra>`,
      }, value((r) => r.constraint_margins), { include: (r) => (num(r.constraint_margins?.[c.name]) ?? 0) < 0 }));
    }
    if (!compare) {
      series.push(recordSeries(first, {
        type: "scatter", mode: "lines", yaxis: yax, name: "true plant (simulated)", legendgroup: "true",
        showlegend: legend, line: { color: MUTED.grey, width: 1.5, dash: "dashdot" },
        hovertemplate: `true ${name} = %{y:.4g} ${c.unit}<extra>cycle %{x}</extra>`,
      }, value((r) => r.truth?.constraint_margins)));
    }
  });
  if (!compare) series.push(shutdownLegend(first));
  finishRows(layout, cons.length);
  return new Chart(el, layout, series, first.run.horizon, () => (compare ? [] : shutdownShapes(first)), onHover);
}

// ---- the dashboard ------------------------------------------------------------------------------

/** @param {HTMLElement} parent @param {string} testid @param {string} caption @param {Record<string, string>} [attrs] */
function figure(parent, testid, caption, attrs = {}) {
  const fig = document.createElement("figure");
  fig.className = "chart";
  fig.dataset.testid = testid;
  for (const [k, v] of Object.entries(attrs)) fig.dataset[k] = v;
  const plot = document.createElement("div");
  plot.className = "plot";
  plot.setAttribute("role", "img");
  plot.setAttribute("aria-label", caption);
  const cap = document.createElement("figcaption");
  cap.className = "sr-only";
  cap.textContent = caption;
  fig.append(plot, cap);
  parent.append(fig);
  return plot;
}

export class Dashboard {
  /**
   * @param {HTMLElement} container
   * @param {"run"|"group"} kind
   * @param {RunView[]} runs
   * @param {(cycle: number | null) => void} [onHover]  the cycle under the mouse (for the readouts)
   */
  constructor(container, kind, runs, onHover) {
    this.container = container;
    this.kind = kind;
    this.runs = runs;
    this.onHover = onHover;
    /** @type {Chart[]} */
    this.charts = [];
    /** @type {Map<number, Chart>} run id -> belief chart */
    this.belief = new Map();
    /** @type {Set<Element>} charts' elements on screen */
    this.visible = new Set();
    /** @type {IntersectionObserver | null} */
    this.observer = null;
    /** @type {(() => void) | null} called when a chart comes into view (to draw it) */
    this.onShown = null;
    /** @type {(() => void) | null} called when a round has drawn every chart (``completed``) */
    this.onDrawn = null;
    /** a chart's drawing is under way (Plotly draws it in this task's microtasks) */
    this.drawing = false;
    /** @param {Chart} c */
    this._wanted = (c) => c.dirty() && (!c.created || this._onScreen(c));
    /** @type {Chart[]} the charts the current round has yet to draw */
    this.round = [];
    this.roundStart = 0;
    this.roundCost = 0;
    /** performance.now() when the next round may start */
    this.roundDue = 0;
    /** every record received before this (performance.timeOrigin + now, ms) is on screen */
    this.completed = 0;
  }

  build() {
    const compare = this.kind === "group";
    const root = document.createElement("div");
    root.className = `charts ${compare ? "compare" : "single"}`;
    const stale = document.createElement("p");
    stale.className = "stale-label";
    stale.dataset.testid = "stale-label";
    root.append(stale);
    this.container.replaceChildren(root);
    const first = this.runs[0];
    const hover = this.onHover;

    const beliefRow = document.createElement("div");
    beliefRow.className = "belief-row";
    root.append(beliefRow);
    this.runs.forEach((run, i) => {
      const st = algoStyle(run.run.algorithm);
      // The baseline's belief is a monitor: it identifies by the least total modifier.
      const caption = `Stacked belief of each candidate model over SS cycles for ${st.label}, run ${run.run.id}`
        + `${monitorOnly(run) ? ` (${MONITOR_ONLY}: it identifies by the least total modifier)` : ""}; `
        + "markers above the stack show the identified model; the band above shows the plant's true state.";
      const el = figure(beliefRow, "belief-chart", caption, { runId: String(run.run.id), algorithm: run.run.algorithm });
      const title = () => {
        const monitor = monitorOnly(run);
        const fig = el.closest("figure");
        if (fig) fig.dataset.monitorOnly = String(monitor);
        if (compare) return `${st.label}: belief per model<br>${monitor ? MONITOR_ONLY : "identifies by it"}`;
        return `Belief per model${monitor ? `, ${MONITOR_ONLY}` : ""} (${st.label}, run #${run.run.id})`;
      };
      const chart = beliefChart(el, run, { title, legend: !compare || i === this.runs.length - 1, onHover: hover });
      this.belief.set(run.run.id, chart);
      this.charts.push(chart);
    });

    const grid = document.createElement("div");
    grid.className = "chart-grid";
    root.append(grid);
    const inputs = figure(grid, "inputs-chart", "Applied and recommended inputs with the plant optimum over SS cycles");
    this.charts.push(inputsChart(inputs, this.runs, { compare, onHover: hover }));
    const econ = figure(grid, "economics-chart", "Economic cost phi over SS cycles, the difference to the baseline, "
      + "and cumulative production");
    this.charts.push(economicsChart(econ, this.runs, { compare, onHover: hover }));
    if (first.info.constraints && first.info.constraints.length) {
      const cons = figure(grid, "constraints-chart", "Constrained quantities against their limits over SS cycles");
      this.charts.push(constraintsChart(cons, this.runs, { compare, onHover: hover }));
    } else {
      const note = document.createElement("p");
      note.className = "note";
      note.dataset.testid = "constraints-none";
      note.textContent = `The ${first.info.case} case has no process constraints: no constraint chart.`;
      grid.append(note);
    }
    if ("IntersectionObserver" in window) {
      // A chart counts as on screen when a third of it shows; one scrolled into view is drawn at once.
      this.observer = new IntersectionObserver((entries) => {
        let shown = false;
        for (const e of entries) {
          if (e.isIntersecting && e.intersectionRatio >= 0.3) {
            shown = shown || !this.visible.has(e.target);
            this.visible.add(e.target);
          } else this.visible.delete(e.target);
        }
        if (shown && this.onShown) this.onShown();
      }, { threshold: [0, 0.3, 0.6, 1] });
      for (const c of this.charts) this.observer.observe(c.el);
    }
  }

  /** Redraw everything from the records at the next update (after a snapshot). */
  markReset() {
    for (const c of this.charts) c.needsReset = true;
    this.roundDue = 0;
  }

  /** On screen: a third of it shows (everything counts when the browser cannot tell).
   * @param {Chart} c */
  _onScreen(c) {
    return !this.observer || this.visible.has(c.el);
  }

  /**
   * Draw what is new, within a time budget (one animation frame's work), in rounds: a round draws
   * every chart on screen that has something new (and a chart never drawn yet), one after the
   * other, as many a frame as the budget allows; the next round starts once the charts have had
   * at most MIN_SHARE of the time since the last one began. A chart off screen (another tab,
   * scrolled away) waits until it comes into view. Returns true while a round is under way or due.
   * ``completed`` is then the time (performance.timeOrigin + now) before which every record
   * received is drawn on every chart on screen.
   * @param {number} budgetMs
   */
  update(budgetMs) {
    const t0 = performance.now();
    if (this.drawing) return true;
    if (!this.round.length) {
      if (!this.charts.some(this._wanted)) {
        this.completed = performance.timeOrigin + t0;
        return false;
      }
      if (t0 < this.roundDue) return true;
      this.round = this.charts.filter(this._wanted);
      this.roundStart = t0;
      this.roundCost = 0;
    }
    this._draw(t0, budgetMs);
    return this.drawing || this.round.length > 0 || this.charts.some(this._wanted);
  }

  /** Draw the round's charts one after the other while this frame's work (since ``t0``) is within
   * ``budgetMs``; a chart Plotly draws in microtasks continues the round from there (same task).
   * A chart that needs a full replot (Chart.update) is drawn first in a frame, so that no task
   * holds a replot and other charts' drawing.
   * @param {number} t0 @param {number} budgetMs @param {boolean} [drew]  a chart drawn this frame */
  _draw(t0, budgetMs, drew = false) {
    while (this.round.length && performance.now() - t0 <= budgetMs) {
      const c = /** @type {Chart} */ (this.round.shift());
      if (!this._wanted(c)) continue;
      const t1 = performance.now();
      const pending = c.update(!drew);
      if (pending === false) {
        this.round.unshift(c); // the next frame
        return;
      }
      drew = true;
      if (pending) {
        this.drawing = true;
        const next = () => {
          this.drawing = false;
          this.roundCost += performance.now() - t1;
          if (this.charts.includes(c)) this._draw(t0, budgetMs, true);
        };
        pending.then(next, (/** @type {unknown} */ exc) => {
          console.error("chart update failed", exc);
          next();
        });
        return;
      }
      this.roundCost += performance.now() - t1;
    }
    if (!this.round.length) {
      this.completed = performance.timeOrigin + this.roundStart;
      this.roundDue = this.roundStart + this.roundCost / MIN_SHARE;
      if (this.onDrawn) this.onDrawn();
    }
  }

  /** Records drawn in each belief chart (its first model's series), by run id. */
  beliefPoints() {
    /** @type {Record<number, number>} */
    const out = {};
    for (const [id, chart] of this.belief) out[id] = chart.drawn(0);
    return out;
  }

  /** Each chart: drawn yet, and whether it has something new to draw. */
  status() {
    return this.charts.map((c) => ({ chart: c.el.closest("figure")?.dataset.testid, created: c.created, dirty: c.dirty(),
      onScreen: this._onScreen(c) }));
  }

  /** Points Plotly holds in each belief chart's first trace (decimated for long runs). */
  beliefPlotted() {
    /** @type {Record<number, number>} */
    const out = {};
    for (const [id, chart] of this.belief) out[id] = chart.points(0);
    return out;
  }

  destroy() {
    if (this.observer) this.observer.disconnect();
    for (const c of this.charts) c.destroy();
    this.charts = [];
    this.belief.clear();
  }
}
