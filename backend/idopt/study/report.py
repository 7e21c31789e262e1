"""Study outputs: a CSV of every run, the aggregate as JSON and Markdown, and a self-contained
HTML report with Plotly figures (belief bands across seeds, identification delays, economics)."""

from __future__ import annotations

import csv
import html
import json
import math
import warnings
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from idopt.engine.output import sanitize
from idopt.study.metrics import aggregate

COLORS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000", "#999999")
DESCRIPTIONS = {
    "fraction_correct": "fraction of cycles with the true model identified (pure states)",
    "fraction_correct_after_settle": "the same, after the settling cycles",
    "false_identifications": "cycles identifying a model that is neither the true state nor a blend end",
    "held_from_cycle": "cycle from which the final true state is identified to the end",
    "shutdown_cycle": "cycle of the N-th consecutive shutdown-state identification",
    "false_shutdown": "shutdown while the plant was not really in the shutdown state",
    "mean_economic_gap": "mean phi_true - phi* over the run's own operating cycles (runs that shut down "
                         "at different cycles are averaged over different windows: compare the next two)",
    "common_window_economic_gap": "mean phi_true - phi* over the cycles where every compared run of the seed "
                                  "operated (the common window)",
    "common_window_cycles": "cycles in the common window of the seed",
    "horizon_mean_economic_gap": "mean phi_true - phi* over the whole horizon, a shut-down cycle counting "
                                 "0 - phi* (its whole optimum value lost)",
    "total_production": "total production over the horizon (true, per SS period; 0 while shut down)",
    "lost_production": "production the plant optimum would have made in the shut-down cycles",
    "constraint_violation_cycles": "cycles with a true constraint violated by more than 1 % of its bound",
    "worst_constraint_violation": "largest true constraint violation",
    "solver_failures": "cycles whose solves failed (input held)",
    "exploration_cycles": "JSDR cycles whose applied alpha is below 0.5 (exploring)",
    "seconds_per_cycle": "wall-clock seconds per cycle (not deterministic)",
}


def describe(metric: str) -> str:
    if metric.startswith("delay_"):
        return f"cycles from the onset of the change to {metric[6:]} to its first identification"
    return DESCRIPTIONS.get(metric, metric)


def fmt(stat: dict, digits: int = 4) -> str:
    if stat["n"] == 0:
        return "-"
    mean = f"{stat['mean']:.{digits}g}"
    ci = "" if math.isnan(stat["ci95"]) else f" ± {stat['ci95']:.2g}"
    missing = "" if stat["n"] == stat["of"] else f" ({stat['n']}/{stat['of']})"
    return mean + ci + missing


def metric_names(summary: dict) -> list[str]:
    names = sorted({k for g in summary.values() for k in g})
    first = [k for k in DESCRIPTIONS if k in names]
    return [k for k in names if k.startswith("delay_")] + [k for k in first if not k.startswith("delay_")] + \
        [k for k in names if k not in DESCRIPTIONS and not k.startswith("delay_")]


def markdown_table(summary: dict, metrics: list[str] | None = None) -> str:
    metrics = metrics or metric_names(summary)
    lines = ["| group | " + " | ".join(metrics) + " |", "|---" * (len(metrics) + 1) + "|"]
    for group, stats in summary.items():
        lines.append(f"| {group} | " + " | ".join(fmt(stats[m]) if m in stats else "-" for m in metrics) + " |")
    return "\n".join(lines) + "\n"


def per_seed_table(rows: list[dict], metrics: list[str] | None = None) -> str:
    """Markdown table of every run: one line per (group, seed)."""
    metrics = metrics or sorted({k for r in rows for k in r["metrics"]})

    def cell(v) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g}"

    lines = ["| group | seed | " + " | ".join(metrics) + " |", "|---" * (len(metrics) + 2) + "|"]
    lines += [f"| {r['group']} | {r['seed']} | " + " | ".join(cell(r["metrics"].get(m)) for m in metrics) + " |"
              for r in rows]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: list[dict]) -> None:
    metrics = sorted({k for r in rows for k in r["metrics"]})
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["group", "algorithm", "seed", "sweep_value", *metrics])
        for r in rows:
            w.writerow([r["group"], r["algorithm"], r["seed"], json.dumps(r["sweep_value"]),
                        *[r["metrics"].get(m) for m in metrics]])


def _belief_figure(rows: list[dict]) -> go.Figure:
    groups = list(dict.fromkeys(r["group"] for r in rows))
    # a policy that does not identify by its belief (the baseline) says so on its panel
    monitor = {r["group"] for r in rows if r["trajectory"].get("belief_monitor_only")}
    titles = [f"{g} (belief monitored only; not its identification)" if g in monitor else g for g in groups]
    fig = make_subplots(rows=len(groups), cols=1, shared_xaxes=True, subplot_titles=titles,
                        vertical_spacing=0.08 if len(groups) < 6 else 0.03)
    models = rows[0]["models"]
    for gi, group in enumerate(groups, start=1):
        runs = [r for r in rows if r["group"] == group]
        n = max(len(r["trajectory"]["cycle"]) for r in runs)
        cycles = list(range(1, n + 1))
        for mi, model in enumerate(models):
            series = np.full((len(runs), n), np.nan)
            for ri, r in enumerate(runs):
                vals = [np.nan if v is None else v for v in r["trajectory"]["belief"][model]]
                series[ri, : len(vals)] = vals
            if np.all(np.isnan(series)) or np.nanmax(series) < 0.05:
                continue  # a model never believed is noise on the chart
            with warnings.catch_warnings():  # cycles after a shutdown have no belief in any run
                warnings.simplefilter("ignore", RuntimeWarning)
                lo, med, hi = (np.nanpercentile(series, q, axis=0) for q in (10, 50, 90))
            color = COLORS[mi % len(COLORS)]
            fig.add_trace(go.Scatter(x=cycles + cycles[::-1], y=list(hi) + list(lo[::-1]), fill="toself",
                                     fillcolor=color, opacity=0.2, line={"width": 0}, hoverinfo="skip",
                                     showlegend=False, legendgroup=model), row=gi, col=1)
            fig.add_trace(go.Scatter(x=cycles, y=med, name=model, line={"color": color}, legendgroup=model,
                                     showlegend=gi == 1), row=gi, col=1)
        fig.update_yaxes(title_text="belief [-]", range=[0, 1], row=gi, col=1)
    fig.update_xaxes(title_text="SS cycle", row=len(groups), col=1)
    fig.update_layout(title="Belief across seeds: median and 10-90 % band", height=260 * len(groups) + 120)
    return fig


def _box_figure(rows: list[dict], metrics: list[str], title: str, unit: str) -> go.Figure:
    """One box per (metric, group), coloured and named by group, every seed shown as a point."""
    fig = go.Figure()
    for g, group in enumerate(dict.fromkeys(r["group"] for r in rows)):
        xs, ys = [], []
        for metric in metrics:
            vals = [r["metrics"].get(metric) for r in rows if r["group"] == group]
            vals = [v for v in vals if v is not None and not (isinstance(v, float) and math.isnan(v))]
            xs += [metric] * len(vals)
            ys += vals
        fig.add_trace(go.Box(x=xs, y=ys, name=group, marker_color=COLORS[g % len(COLORS)], boxpoints="all"))
    fig.update_layout(title=title, boxmode="group", yaxis_title=unit, legend_title_text="group")
    return fig


def write_report(path: Path, title: str, command: str, rows: list[dict], summary: dict) -> None:
    metrics = metric_names(summary)
    delays = [m for m in metrics if m.startswith("delay_")]
    figs = [_belief_figure(rows)]
    if delays:
        figs.append(_box_figure(rows, delays, "Identification delays per seed", "cycles"))
    gaps = [m for m in ("mean_economic_gap", "common_window_economic_gap", "horizon_mean_economic_gap")
            if m in metrics]
    figs.append(_box_figure(rows, gaps, "Economic gap to the plant optimum per seed", "phi_true - phi* per cycle"))
    if any("total_production" in r["metrics"] for r in rows):
        figs.append(_box_figure(rows, ["total_production"], "Total production per seed", "production"))
    head = "".join(f"<th>{html.escape(g)}</th>" for g in summary)
    body = "".join(
        f"<tr><td title='{html.escape(describe(m))}'>{html.escape(m)}</td>"
        + "".join(f"<td>{html.escape(fmt(summary[g][m]) if m in summary[g] else '-')}</td>" for g in summary)
        + "</tr>" for m in metrics)
    parts = [pio.to_html(f, include_plotlyjs=(i == 0), full_html=False) for i, f in enumerate(figs)]
    legend = "".join(f"<li><b>{html.escape(m)}</b>: {html.escape(describe(m))}</li>" for m in metrics)
    path.write_text(f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>{html.escape(title)}</title><style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #999;padding:4px 8px;text-align:right}}td:first-child{{text-align:left}}</style></head>
<body><h1>{html.escape(title)}</h1><p><code>{html.escape(command)}</code></p>
<p>Mean ± 95 % confidence half-width over seeds; (n/N) when a metric is defined in n of N runs.</p>
<table><tr><th>metric</th>{head}</tr>{body}</table><ul>{legend}</ul>{"".join(parts)}</body></html>
""")


def write_outputs(out_dir: Path, title: str, command: str, rows: list[dict]) -> dict:
    """Write metrics.csv, summary.json, summary.md and report.html; return the aggregate."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = aggregate(rows)
    write_csv(out_dir / "metrics.csv", rows)
    (out_dir / "summary.json").write_text(json.dumps(sanitize(summary), indent=1))
    (out_dir / "summary.md").write_text(markdown_table(summary))
    write_report(out_dir / "report.html", title, command, rows, summary)
    return summary
