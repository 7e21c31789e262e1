// Live Plotly charts of one run, or of a comparison group (three runs on the same axes).
//
// Each chart is drawn once with Plotly.newPlot; new cycles are appended with Plotly.extendTraces,
// and a fresh snapshot (after a reload or a gap) redraws it with Plotly.react. Every layout has a
// constant uirevision, so the operator's zoom and pan survive both.
//
// A chart is a list of "series": a Plotly trace plus how to get its points from a run's records.
// A series remembers how many records it has drawn; appending draws the rest.

const P = () => window.Plotly;

// Okabe-Ito palette (colour-blind safe), plus a neutral grey.
export const OI = {
  black: "#000000", orange: "#E69F00", sky: "#56B4E9", green: "#009E73", yellow: "#F0E442",
  blue: "#0072B2", vermillion: "#D55E00", purple: "#CC79A7", grey: "#999999",
};
const GENERIC_MODEL_COLOURS = [OI.orange, OI.sky, OI.green, OI.yellow, OI.blue, OI.vermillion, OI.purple, OI.grey,
  OI.black];
const SUBSEA_MODEL_COLOURS = { H: OI.blue, D1: OI.yellow, D2: OI.vermillion };
const SYMBOLS = ["circle", "square", "diamond", "triangle-up", "x", "triangle-down", "star", "cross", "hexagon"];
export const ALGORITHMS = {
  baseline: { label: "baseline", colour: OI.orange, symbol: "circle", dash: "solid" },
  ecm: { label: "ECM", colour: OI.blue, symbol: "square", dash: "solid" },
  jsdr: { label: "JSDR", colour: OI.purple, symbol: "diamond", dash: "solid" },
};
const CYCLE_AXIS = "SS cycle (steady-state period, count)";
const PLOT_CONFIG = {
  displaylogo: false, responsive: true, scrollZoom: false,
  modeBarButtonsToRemove: ["lasso2d", "select2d", "toImage"],
};

export function algoStyle(algorithm) {
  return ALGORITHMS[algorithm] || { label: algorithm, colour: OI.grey, symbol: "circle", dash: "solid" };
}

export function modelColours(models) {
  const subsea = models.every((m) => m in SUBSEA_MODEL_COLOURS);
  const out = {};
  models.forEach((m, i) => {
    out[m] = subsea ? SUBSEA_MODEL_COLOURS[m] : GENERIC_MODEL_COLOURS[i % GENERIC_MODEL_COLOURS.length];
  });
  return out;
}

function rgba(hex, alpha) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255},${(n >> 8) & 255},${n & 255},${alpha})`;
}

const num = (v) => (typeof v === "number" && Number.isFinite(v) ? v : null);
const running = (r) => r.plant_state !== "shutdown";
const unitText = (u) => (u && u !== "-" ? u : "–, dimensionless");
const pretty = (state) => String(state).replaceAll("->", "→");
/** P_co_min -> P_co: the quantity a bound constrains. */
const constrainedName = (name) => name.replace(/_(min|max|lower|upper)$/, "");

// ---- series -------------------------------------------------------------------------------------

/** A series over a run's records: y(record) (null: a gap), x(record) (default: its cycle),
 * include(record) (false: no point at all). */
function recordSeries(run, trace, y, opts = {}) {
  return {
    trace, drawn: 0,
    available: () => run.records.length,
    point(i) {
      const r = run.records[i];
      if (!r || (opts.include && !opts.include(r))) return null;
      const v = y(r, i);
      return [opts.x ? opts.x(r) : r.cycle, v === undefined ? null : v];
    },
  };
}

/** phi of a run minus phi of the group's baseline at the same cycle (both must have got there). */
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

/** A fixed line (x[i], y[i]): a reference drawn as a trace rather than a shape, so that its axis
 * always holds data (Plotly draws an axis holding none at NaN positions, beside axes that do). */
function fixedSeries(trace, x, y) {
  return { trace, drawn: x.length, available: () => x.length, point: (i) => [x[i], y[i]] };
}

function pointsOf(series, from, to) {
  const x = [], y = [];
  for (let i = from; i < to; i += 1) {
    const p = series.point(i);
    if (p) {
      x.push(p[0]);
      y.push(p[1]);
    }
  }
  return { x, y };
}

// ---- layout helpers -------------------------------------------------------------------------------

function baseLayout(title, height, horizon) {
  return {
    uirevision: "operator", // constant: user zoom/pan are kept across react and extendTraces
    height,
    autosize: true,
    margin: { l: 78, r: 18, t: 40, b: 46 },
    title: { text: title, x: 0.01, xanchor: "left", font: { size: 15 } },
    font: { family: "system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif", size: 12, color: "#1a1a1a" },
    paper_bgcolor: "#ffffff",
    plot_bgcolor: "#ffffff",
    hovermode: "closest",
    showlegend: true,
    legend: { orientation: "h", x: 0, y: -0.2, yanchor: "top", font: { size: 11 }, tracegroupgap: 2 },
    xaxis: {
      title: { text: CYCLE_AXIS, standoff: 6 }, range: [0.5, horizon + 1.5], autorange: false,
      gridcolor: "#e6e6e6", zeroline: false, linecolor: "#444", ticks: "outside", mirror: true, showline: true,
    },
    shapes: [],
    annotations: [],
  };
}

function yAxis(title, domain, extra = {}) {
  return {
    title: { text: title, standoff: 4 }, domain, gridcolor: "#e6e6e6", zeroline: false, linecolor: "#444",
    ticks: "outside", mirror: true, showline: true, automargin: true, exponentformat: "e", ...extra,
  };
}

/** Stacked subplots (rows) sharing the x axis: [domain of row 0 (top), ...]. */
function rowDomains(n, gap = 0.1) {
  const h = (1 - gap * (n - 1)) / n;
  return Array.from({ length: n }, (_, i) => {
    const top = 1 - i * (h + gap);
    return [Math.max(0, top - h), top];
  });
}

/** The shared x axis sits under the bottom row; the legend under it. */
function finishRows(layout, rows) {
  layout.xaxis.anchor = axisRef(rows - 1);
  layout.legend.y = -0.08 - 40 / layout.height;
}

const axisKey = (i) => (i === 0 ? "yaxis" : `yaxis${i + 1}`);
const axisRef = (i) => (i === 0 ? "y" : `y${i + 1}`);

/** The plant's true state per cycle (info.schedule) as labelled bands above the belief stack,
 * with dotted lines where it changed. */
function scheduleShapes(info, colours, band) {
  const sched = (info && info.schedule) || [];
  if (!sched.length) return [];
  const segments = [];
  for (const s of sched) {
    const last = segments[segments.length - 1];
    if (last && last.state === s.state) last.to = s.cycle;
    else segments.push({ state: s.state, from: s.cycle, to: s.cycle });
  }
  const shapes = [];
  segments.forEach((seg, i) => {
    const parts = String(seg.state).split("->");
    const target = parts[parts.length - 1];
    const blend = parts.length > 1;
    const colour = colours[target] || OI.grey;
    shapes.push({
      type: "rect", xref: "x", yref: "y", x0: seg.from - 0.5, x1: seg.to + 0.5, y0: band[0], y1: band[1],
      fillcolor: rgba(colour, blend ? 0.3 : 0.65), line: { color: "#333", width: 0.5 }, layer: "above",
      label: { text: pretty(seg.state), font: { size: 10, color: "#000" }, textposition: "middle center" },
      name: "schedule",
    });
    if (i > 0) {
      shapes.push({
        type: "line", xref: "x", yref: "y", x0: seg.from - 0.5, x1: seg.from - 0.5, y0: 0, y1: band[1],
        line: { color: "#222", width: 1.2, dash: "dot" }, layer: "above", name: "schedule-change",
      });
    }
  });
  return shapes;
}

/** Grey bands over the cycles the plant was shut down (from the records). */
function shutdownShapes(run, label = true, position = "middle center") {
  const shapes = [];
  let start = null, prev = null;
  const close = () => {
    if (start === null) return;
    shapes.push({
      type: "rect", xref: "x", yref: "paper", x0: start - 0.5, x1: prev + 0.5, y0: 0, y1: 1,
      fillcolor: "rgba(80,80,80,0.16)", line: { width: 0 }, layer: "below",
      label: label ? { text: "plant shut down", font: { size: 11, color: "#222" }, textposition: position,
        textangle: -90 } : undefined,
      name: "shutdown",
    });
    start = null;
  };
  for (const r of run.records) {
    if (r.plant_state === "shutdown") {
      if (start === null) start = r.cycle;
      prev = r.cycle;
    } else close();
  }
  close();
  return shapes;
}

function hline(y, yref, text, dash = "dash") {
  return {
    type: "line", xref: "paper", x0: 0, x1: 1, yref, y0: y, y1: y, layer: "above",
    line: { color: "#000", width: 1.5, dash },
    label: text ? { text, font: { size: 11 }, textposition: "start", yanchor: "bottom" } : undefined,
  };
}

/** A readable label on a limit line (right end, on a white ground). */
function limitNote(y, yref, text) {
  return {
    xref: "paper", x: 1, xanchor: "right", yref, y, yanchor: "bottom", text, showarrow: false,
    font: { size: 11, color: "#000" }, bgcolor: "rgba(255,255,255,0.85)", bordercolor: "#000", borderwidth: 1,
    borderpad: 2,
  };
}

// ---- a chart ---------------------------------------------------------------------------------------

class Chart {
  constructor(el, layout, series, dynamicShapes = () => []) {
    this.el = el;
    this.layout = layout; // the constant part; shapes = layout.shapes + dynamicShapes()
    this.series = series;
    this.dynamicShapes = dynamicShapes;
    this.shapesKey = "";
    this.needsReset = true;
    this.created = false;
  }

  _figure() {
    const traces = this.series.map((s) => {
      const n = s.available();
      const { x, y } = pointsOf(s, 0, n);
      s.drawn = n;
      return { ...s.trace, x, y };
    });
    const dyn = this.dynamicShapes();
    this.shapesKey = JSON.stringify(dyn);
    const layout = structuredClone(this.layout);
    layout.shapes = [...layout.shapes, ...dyn];
    return { traces, layout };
  }

  async draw() {
    const { traces, layout } = this._figure();
    if (!this.created) {
      await P().newPlot(this.el, traces, layout, PLOT_CONFIG);
      this.created = true;
    } else {
      await P().react(this.el, traces, layout, PLOT_CONFIG);
    }
    this.needsReset = false;
  }

  async extend() {
    if (this.needsReset || !this.created) return this.draw();
    const xs = [], ys = [], idx = [];
    this.series.forEach((s, i) => {
      const n = s.available();
      if (n < s.drawn) {
        this.needsReset = true;
        return;
      }
      if (n === s.drawn) return;
      const { x, y } = pointsOf(s, s.drawn, n);
      s.drawn = n;
      if (x.length) {
        xs.push(x);
        ys.push(y);
        idx.push(i);
      }
    });
    if (this.needsReset) return this.draw();
    if (idx.length) await P().extendTraces(this.el, { x: xs, y: ys }, idx);
    const dyn = this.dynamicShapes();
    const key = JSON.stringify(dyn);
    if (key !== this.shapesKey) {
      this.shapesKey = key;
      await P().relayout(this.el, { shapes: [...structuredClone(this.layout.shapes), ...dyn] });
    }
    return undefined;
  }

  /** Points in trace i (as Plotly holds them). */
  points(i = 0) {
    const d = this.el.data && this.el.data[i];
    return d && d.x ? d.x.length : 0;
  }

  destroy() {
    if (this.created) P().purge(this.el);
  }
}

// ---- chart builders --------------------------------------------------------------------------------

const BELIEF_BAND = [1.1, 1.22];
const IDENTIFIED_Y = 1.05;

function beliefChart(el, run, { title, legend = true, shutdownLabel = true }) {
  const info = run.info;
  const models = info.models;
  const colours = modelColours(models);
  const series = [];
  models.forEach((m) => {
    series.push(recordSeries(run, {
      type: "scatter", mode: "lines", name: m, legendgroup: m, stackgroup: "belief",
      line: { width: 0.6, color: colours[m] }, fillcolor: rgba(colours[m], 0.78),
      hovertemplate: `P(${m}) = %{y:.3f}<extra>cycle %{x}</extra>`,
    }, (r) => (r.belief ? num(r.belief[m]) ?? 0 : 0)));
  });
  models.forEach((m, j) => {
    series.push(recordSeries(run, {
      type: "scatter", mode: "markers", name: `identified ${m}`, legendgroup: m, showlegend: false,
      marker: { symbol: SYMBOLS[j % SYMBOLS.length], size: 7, color: colours[m], line: { color: "#000", width: 0.8 } },
      hovertemplate: `identified: ${m}<extra>cycle %{x}</extra>`,
    }, () => IDENTIFIED_Y, { include: (r) => r.identified === m }));
  });
  const hasSchedule = info.schedule && info.schedule.length;
  const layout = baseLayout(title, 330, run.run.horizon);
  layout.showlegend = legend;
  layout.legend = { orientation: "v", x: 1.01, y: 1, xanchor: "left", font: { size: 11 }, title: { text: "model" },
    tracegroupgap: 2 };
  layout.margin.r = legend ? 70 : 18;
  layout.yaxis = yAxis("belief P(model) (probability, –)", [0, 1], {
    range: [0, hasSchedule ? 1.24 : 1.09], autorange: false,
    tickvals: [0, 0.25, 0.5, 0.75, 1, IDENTIFIED_Y, ...(hasSchedule ? [1.16] : [])],
    ticktext: ["0", "0.25", "0.5", "0.75", "1", "identified", ...(hasSchedule ? ["true state"] : [])],
  });
  layout.shapes = scheduleShapes(info, colours, BELIEF_BAND);
  return new Chart(el, layout, series, () => shutdownShapes(run, shutdownLabel, "middle center"));
}

function inputsChart(el, runs, { compare }) {
  const first = runs[0];
  const inputs = first.info.inputs;
  const doms = rowDomains(inputs.length, 0.14);
  const rowH = 190;
  const layout = baseLayout(compare ? "Applied inputs of the three algorithms, with the plant optimum"
    : "Inputs: applied, recommended next, plant optimum", inputs.length * rowH + 110, first.run.horizon);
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
          line: { width: 0, color: OI.sky }, hovertemplate: `α band lower %{y:.4g}<extra>for cycle %{x}</extra>`,
        }, band("lower"), { x: (r) => r.cycle + 1 }));
        series.push(recordSeries(run, {
          type: "scatter", mode: "lines", yaxis: yax, name: "JSDR α band", showlegend: legend, legendgroup: "band",
          fill: "tonexty", fillcolor: rgba(OI.sky, 0.45), line: { width: 0, color: OI.sky },
          hovertemplate: `α band upper %{y:.4g}<extra>for cycle %{x}</extra>`,
        }, band("upper"), { x: (r) => r.cycle + 1 }));
      }
      series.push(recordSeries(run, {
        type: "scatter", mode: "lines+markers", yaxis: yax, name: "applied", legendgroup: "applied", showlegend: legend,
        line: { color: OI.blue, width: 2.2 }, marker: { size: 4, color: OI.blue },
        hovertemplate: `applied ${inp.name} = %{y:.4g} ${inp.unit}<extra>cycle %{x}</extra>`,
      }, u("u_applied")));
      series.push(recordSeries(run, {
        type: "scatter", mode: "lines", yaxis: yax, name: "recommended next (u_next)", legendgroup: "next",
        showlegend: legend, line: { color: OI.vermillion, width: 2, dash: "dash" },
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
      line: { color: OI.black, width: 2, dash: "dot" },
      hovertemplate: `optimum ${inp.name} = %{y:.4g} ${inp.unit}<extra>cycle %{x}</extra>`,
    }, (r) => (running(r) && r.optimum ? num(r.optimum.u[inp.name]) : null)));
  });
  finishRows(layout, inputs.length);
  return new Chart(el, layout, series, () => (compare ? [] : shutdownShapes(first)));
}

function economicsChart(el, runs, { compare }) {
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
          line: { color: OI.blue, width: 2 }, marker: { size: 4, color: OI.blue },
          hovertemplate: `φ measured = %{y:.5g} ${unit}<extra>cycle %{x}</extra>`,
        }, (r) => num(r.phi)));
        series.push(recordSeries(first, {
          type: "scatter", mode: "lines", yaxis: yax, name: "φ of the true plant (simulated)", legendgroup: "phitrue",
          line: { color: OI.grey, width: 1.5, dash: "dashdot" },
          hovertemplate: `φ true = %{y:.5g} ${unit}<extra>cycle %{x}</extra>`,
        }, (r) => num(r.truth?.phi)));
      }
      series.push(recordSeries(first, {
        type: "scatter", mode: "lines", yaxis: yax, name: "plant optimum φ", legendgroup: "optimum",
        line: { color: OI.black, width: 2, dash: "dot" },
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
          line: { color: OI.vermillion, width: 2 }, marker: { size: 4, color: OI.vermillion, symbol: "square" },
          hovertemplate: `φ − baseline = %{y:.4g} ${unit}<extra>cycle %{x}</extra>`,
        }, (r) => num(r.phi_vs_baseline)));
      }
    } else {
      const pu = info.production_unit;
      layout[axisKey(k)] = yAxis(`cumulative production<br>(${pu} × SS periods)`, doms[k],
        { exponentformat: "SI" });
      for (const run of compare ? runs : [first]) {
        const st = compare ? algoStyle(run.run.algorithm) : { label: "cumulative production", colour: OI.green,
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
  finishRows(layout, rows.length);
  return new Chart(el, layout, series, () => (compare ? [] : shutdownShapes(first)));
}

/** Constraint chart: each constraint's quantity against its limit (P_co against 10 MPa).
 * A one-sided bound: value = lower + margin (or upper − margin); two-sided: the margin itself. */
function constraintsChart(el, runs, { compare }) {
  const first = runs[0];
  const cons = first.info.constraints;
  const doms = rowDomains(cons.length, 0.16);
  const layout = baseLayout(compare ? "Constraints of the three algorithms" : "Constraints",
    cons.length * 180 + 110, first.run.horizon);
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
      const st = compare ? algoStyle(run.run.algorithm) : { label: "measured", colour: OI.blue, symbol: "circle" };
      series.push(recordSeries(run, {
        type: "scatter", mode: "lines+markers", yaxis: yax, name: st.label, legendgroup: compare ? run.run.algorithm : "m",
        showlegend: legend, line: { color: st.colour, width: 2 }, marker: { symbol: st.symbol, size: 4, color: st.colour },
        hovertemplate: `${st.label}: ${name} = %{y:.4g} ${c.unit}<extra>cycle %{x}</extra>`,
      }, value((r) => r.constraint_margins)));
    }
    if (!compare) {
      series.push(recordSeries(first, {
        type: "scatter", mode: "lines", yaxis: yax, name: "true plant (simulated)", legendgroup: "true",
        showlegend: legend, line: { color: OI.grey, width: 1.5, dash: "dashdot" },
        hovertemplate: `true ${name} = %{y:.4g} ${c.unit}<extra>cycle %{x}</extra>`,
      }, value((r) => r.truth?.constraint_margins)));
    }
  });
  finishRows(layout, cons.length);
  return new Chart(el, layout, series, () => (compare ? [] : shutdownShapes(first)));
}

// ---- the dashboard ------------------------------------------------------------------------------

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
   * @param {object[]} runs  run views: {run (RunOut), info, records, cumProduction}
   */
  constructor(container, kind, runs) {
    this.container = container;
    this.kind = kind;
    this.runs = runs;
    this.charts = [];
    this.belief = new Map(); // run id -> belief chart
  }

  build() {
    const compare = this.kind === "group";
    const root = document.createElement("div");
    root.className = `charts ${compare ? "compare" : "single"}`;
    this.container.replaceChildren(root);
    const first = this.runs[0];

    const beliefRow = document.createElement("div");
    beliefRow.className = "belief-row";
    root.append(beliefRow);
    this.runs.forEach((run, i) => {
      const st = algoStyle(run.run.algorithm);
      const title = compare ? `${st.label}: belief per model` : `Belief per model (${st.label}, run #${run.run.id})`;
      const caption = `Stacked belief of each candidate model over SS cycles for ${st.label}, run ${run.run.id}; `
        + "markers above the stack show the identified model; the band above shows the plant's true state.";
      const el = figure(beliefRow, "belief-chart", caption, { runId: String(run.run.id),
        algorithm: run.run.algorithm });
      const chart = beliefChart(el, run, { title, legend: !compare || i === this.runs.length - 1 });
      this.belief.set(run.run.id, chart);
      this.charts.push(chart);
    });

    const grid = document.createElement("div");
    grid.className = "chart-grid";
    root.append(grid);
    const inputs = figure(grid, "inputs-chart", "Applied and recommended inputs with the plant optimum over SS cycles");
    this.charts.push(inputsChart(inputs, this.runs, { compare }));
    const econ = figure(grid, "economics-chart", "Economic cost phi over SS cycles, the difference to the baseline, "
      + "and cumulative production");
    this.charts.push(economicsChart(econ, this.runs, { compare }));
    if (first.info.constraints && first.info.constraints.length) {
      const cons = figure(grid, "constraints-chart", "Constrained quantities against their limits over SS cycles");
      this.charts.push(constraintsChart(cons, this.runs, { compare }));
    } else {
      const note = document.createElement("p");
      note.className = "note";
      note.dataset.testid = "constraints-none";
      note.textContent = `The ${first.info.case} case has no process constraints: no constraint chart.`;
      grid.append(note);
    }
  }

  /** Redraw everything from the records at the next update (after a snapshot). */
  markReset() {
    for (const c of this.charts) c.needsReset = true;
  }

  async update() {
    for (const c of this.charts) {
      // eslint-disable-next-line no-await-in-loop
      await c.extend();
    }
  }

  /** Points in each belief chart (the first model's stacked trace), by run id. */
  beliefPoints() {
    const out = {};
    for (const [id, chart] of this.belief) out[id] = chart.points(0);
    return out;
  }

  destroy() {
    for (const c of this.charts) c.destroy();
    this.charts = [];
    this.belief.clear();
  }
}
