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
from idopt.study.metrics import HOLD_CYCLES, aggregate
from idopt.study.pareto import PAIRED_HEADER as VS_REFERENCE_HEADER
from idopt.study.pareto import paired_against_reference, pareto_points, trade_off_figures
from idopt.study.pareto import paired_cells as vs_reference_cells
from idopt.study.pareto import paired_markdown as against_reference_markdown
from idopt.study.statistics import censoring_metric, event_metrics, fmt_interval, fmt_p, paired_table, survival_of

COLORS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000", "#999999")
DESCRIPTIONS = {
    "fraction_correct": "fraction of operating cycles identifying the plant's dominant model (largest true weight)",
    "fraction_correct_after_settle": "the same, after the settling cycles",
    "held_from_cycle": "cycle from which the final dominant model is identified to the end",
    "premature_shutdown": "shutdown while the plant's true weight of the shutdown model was below 0.5 (0 if none)",
    "shutdown_after_crossing": "cycles from the shutdown model becoming dominant to the shutdown (negative: before)",
    "shutdown_cycle": "cycle of the N-th consecutive shutdown-state identification",
    "mean_economic_gap": "mean phi_true - phi* over the run's own operating cycles (runs that shut down "
    "at different cycles are averaged over different windows: compare the next two)",
    "common_window_economic_gap": "mean phi_true - phi* over the cycles where every compared run of the seed "
    "operated (the common window)",
    "common_window_cycles": "cycles in the common window of the seed",
    "horizon_mean_economic_gap": "mean phi_true - phi* over the whole horizon, a shut-down cycle counting "
    "0 - phi* (its whole optimum value lost)",
    "total_production": "total production over the horizon (true, per SS period; 0 while shut down)",
    "lost_production": "production the plant optimum would have made in the shut-down cycles",
    "exploration_cycles": "JSDR cycles whose next input differs from ECM's at the same state by more than 1 % of "
    "an input's range",
    "information_after_exploring": "entropy drop of the belief (nats) at the measurement after an exploring move",
    "information_gain": "mean entropy drop of the belief per measurement (nats, realised)",
    "expected_information": "mean JS of the predictions at the applied input (nats, expected)",
    "saturation": "mean JS / H(rho) at the applied input (1: any input settles the belief)",
    "neighbour_kl": "median KL between the plant's dominant model and its nearest rival at the applied input (nats)",
    "constraint_violation_cycles": "cycles with a true constraint violated by more than 1 % of its bound",
    "worst_constraint_violation": "largest true constraint violation",
    "solver_failures": "cycles whose solves failed (input held)",
    "label_fraction_correct": "labels: fraction of purely-labelled cycles with that model identified",
    "label_false_identifications": "labels: cycles identifying neither the label nor an end of its blend",
    "label_false_shutdown": "labels: shutdown at a cycle not labelled with the shutdown model",
    "alpha_exploring_cycles": "labels: JSDR cycles whose applied alpha is below 0.5 (the rule's label, not a move)",
    "seconds_per_cycle": "wall-clock seconds per cycle (not deterministic)",
    "shutdown_plant_weight": "the plant's blend weight of the shutdown model at the shutdown (truth.health)",
}
#: bookkeeping metrics (censoring times), in the CSV but not in the tables
HIDDEN = ("last_operating_cycle", "followup_")


def describe(metric: str) -> str:
    if metric.startswith("time_to_identify_"):
        return (
            f"cycles from {metric[17:]} becoming the plant's dominant model to holding it "
            f"({HOLD_CYCLES} identifications in a row)"
        )
    if metric.startswith("label_delay_"):
        return f"labels: cycles from the onset of the labelled change to {metric[12:]} to its first identification"
    return DESCRIPTIONS.get(metric, metric)


def fmt(stat: dict, digits: int = 4) -> str:
    """``mean ± half-width (n/N)``; a time to an event: ``KM median [95 % CI] (events/at risk)``."""
    if "km_median" in stat:
        return fmt_km(stat, digits)
    if stat["n"] == 0:
        return "-"
    mean = f"{stat['mean']:.{digits}g}"
    ci = "" if math.isnan(stat["ci95"]) else f" ± {stat['ci95']:.2g}"
    missing = "" if stat["n"] == stat["of"] else f" ({stat['n']}/{stat['of']})"
    return mean + ci + missing


def fmt_km(stat: dict, digits: int = 4) -> str:
    if not stat.get("at_risk"):
        return "-"
    events = f"({stat['events']}/{stat['at_risk']})"

    def v(x) -> str:
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}g}"

    if v(stat["km_median"]) == "-":
        return f"not reached {events}"
    high = "n.r." if v(stat["km_high"]) == "-" else v(stat["km_high"])
    return f"{v(stat['km_median'])} [{v(stat['km_low'])}, {high}] {events}"


def metric_names(summary: dict) -> list[str]:
    names = sorted({k for g in summary.values() for k in g if not k.startswith(HIDDEN)})
    times = [k for k in names if k.startswith("time_to_identify_")]
    first = [k for k in DESCRIPTIONS if k in names]
    return times + first + [k for k in names if k not in DESCRIPTIONS and k not in times]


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
    lines += [
        f"| {r['group']} | {r['seed']} | " + " | ".join(cell(r["metrics"].get(m)) for m in metrics) + " |" for r in rows
    ]
    return "\n".join(lines) + "\n"


def _num(v, digits: int = 4) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}g}"


PAIRED_HEADER = (
    "metric",
    "a",
    "b",
    "pairs",
    "mean a",
    "mean b",
    "mean b − a",
    "95 % CI (t)",
    "95 % CI (BCa bootstrap)",
    "b<a / = / b>a",
    "Wilcoxon p",
)


def paired_cells(e: dict) -> list[str]:
    """One paired comparison as table cells (see PAIRED_HEADER)."""
    censored = censoring_metric(e["metric"]) is not None
    return [
        e["metric"],
        e["a"],
        e["b"],
        f"{e['n']}/{e['of']}" if e["n"] != e["of"] else str(e["n"]),
        _num(e["mean_a"]),
        _num(e["mean_b"]),
        _num(e["mean_diff"]) + (" (both observed)" if censored else ""),
        fmt_interval(e["t_low"], e["t_high"]),
        fmt_interval(e["boot_low"], e["boot_high"]),
        f"{e['b_lower']} / {e['ties']} / {e['b_higher']}",
        fmt_p(e["p_wilcoxon"]),
    ]


def paired_markdown(entries: list[dict]) -> str:
    lines = ["| " + " | ".join(PAIRED_HEADER) + " |", "|---" * len(PAIRED_HEADER) + "|"]
    lines += ["| " + " | ".join(paired_cells(e)) + " |" for e in entries]
    return "\n".join(lines) + "\n"


def survival_markdown(rows: list[dict]) -> str:
    events = event_metrics(rows)
    groups = list(dict.fromkeys(r["group"] for r in rows))
    lines = ["| group | " + " | ".join(events) + " |", "|---" * (len(events) + 1) + "|"]
    for g in groups:
        sub = [r for r in rows if r["group"] == g]
        cells = []
        for ev in events:
            km = survival_of(sub, ev)
            cells.append(
                fmt_km(
                    {
                        "km_median": km.median,
                        "km_low": km.median_low,
                        "km_high": km.median_high,
                        "events": km.events,
                        "at_risk": km.n,
                    }
                )
            )
        lines.append(f"| {g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


SUMMARY_NOTES = """Descriptive columns: mean ± 95 % t half-width over seeds, (n/N) where a metric exists in n of N
runs. Times to an event (label_delay_*, time_to_identify_*, held_from_cycle, shutdown_cycle) are Kaplan-Meier medians
[95 % interval] (events/runs): a run that never reaches the event is censored at the end of its
operation (n.r.: the interval's edge is not reached). Comparisons are **paired**: every group sees
the same noise at a seed, so b − a is taken per seed; censored times rank after every observed one
in the Wilcoxon signed-rank test, and their mean difference is over the pairs where both are observed.
"""


def summary_markdown(rows: list[dict], summary: dict, paired: list[dict]) -> str:
    parts = ["## Descriptive (unpaired)\n", markdown_table(summary)]
    if event_metrics(rows):
        parts += ["\n## Time to an event (Kaplan-Meier)\n", survival_markdown(rows)]
    if paired:
        parts += ["\n## Paired comparisons (b − a per seed)\n", paired_markdown(paired)]
    parts += ["\n", SUMMARY_NOTES]
    return "".join(parts)


def _steps(t: list[float], y: list[float]) -> tuple[list[float], list[float]]:
    """A right-continuous step function as a polyline (for a filled band)."""
    xs, ys = [], []
    for i, (ti, yi) in enumerate(zip(t, y, strict=True)):
        if i:
            xs.append(ti)
            ys.append(y[i - 1])
        xs.append(ti)
        ys.append(yi)
    return xs, ys


def survival_figure(rows: list[dict]) -> go.Figure | None:
    """Kaplan-Meier curves of every time to an event, one panel each, a curve per group."""
    events = event_metrics(rows)
    if not events:
        return None
    groups = list(dict.fromkeys(r["group"] for r in rows))
    fig = make_subplots(
        rows=len(events),
        cols=1,
        subplot_titles=[describe(e) for e in events],
        vertical_spacing=0.12 if len(events) < 4 else 0.06,
    )
    for ei, ev in enumerate(events, start=1):
        for gi, g in enumerate(groups):
            km = survival_of([r for r in rows if r["group"] == g], ev)
            if km.n == 0:
                continue
            color = COLORS[gi % len(COLORS)]
            t = [0.0, *km.times]
            xh, yh = _steps(t, [1.0, *km.high])
            xl, yl = _steps(t, [1.0, *km.low])
            fig.add_trace(
                go.Scatter(
                    x=xh + xl[::-1],
                    y=yh + yl[::-1],
                    fill="toself",
                    fillcolor=color,
                    opacity=0.15,
                    line={"width": 0},
                    hoverinfo="skip",
                    showlegend=False,
                    legendgroup=g,
                ),
                row=ei,
                col=1,
            )
            fig.add_trace(
                go.Scatter(
                    x=t,
                    y=[1.0, *km.survival],
                    mode="lines",
                    line={"shape": "hv", "color": color},
                    name=f"{g} ({km.events}/{km.n})",
                    legendgroup=g,
                    showlegend=True,
                ),
                row=ei,
                col=1,
            )
        fig.update_yaxes(title_text="not yet [-]", range=[0, 1.02], row=ei, col=1)
        fig.update_xaxes(title_text="cycles" if not ev.endswith("cycle") else "SS cycle", row=ei, col=1)
    fig.update_layout(
        title="Time to an event: Kaplan-Meier survival (censored at the end of operation), 95 % log-log band",
        height=320 * len(events) + 120,
    )
    return fig


def csv_cell(metrics: dict, key: str):
    """A metric in a CSV: empty when the run has no such metric, ``nan`` when it is defined but
    missing (an event that never happened: a censored time)."""
    if key not in metrics:
        return ""
    v = metrics[key]
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else v


def write_csv(path: Path, rows: list[dict]) -> None:
    metrics = sorted({k for r in rows for k in r["metrics"]})
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["group", "algorithm", "seed", "sweep_value", *metrics])
        for r in rows:
            w.writerow(
                [
                    r["group"],
                    r["algorithm"],
                    r["seed"],
                    json.dumps(r["sweep_value"]),
                    *[csv_cell(r["metrics"], m) for m in metrics],
                ]
            )


def _belief_figure(rows: list[dict]) -> go.Figure:
    groups = list(dict.fromkeys(r["group"] for r in rows))
    # a policy that does not identify by its belief (the baseline) says so on its panel
    monitor = {r["group"] for r in rows if r["trajectory"].get("belief_monitor_only")}
    titles = [f"{g} (belief monitored only; not its identification)" if g in monitor else g for g in groups]
    fig = make_subplots(
        rows=len(groups),
        cols=1,
        shared_xaxes=True,
        subplot_titles=titles,
        vertical_spacing=0.08 if len(groups) < 6 else 0.03,
    )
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
            fig.add_trace(
                go.Scatter(
                    x=cycles + cycles[::-1],
                    y=list(hi) + list(lo[::-1]),
                    fill="toself",
                    fillcolor=color,
                    opacity=0.2,
                    line={"width": 0},
                    hoverinfo="skip",
                    showlegend=False,
                    legendgroup=model,
                ),
                row=gi,
                col=1,
            )
            fig.add_trace(
                go.Scatter(x=cycles, y=med, name=model, line={"color": color}, legendgroup=model, showlegend=gi == 1),
                row=gi,
                col=1,
            )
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


def _html_table(header: list[str] | tuple[str, ...], body: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in body)
    return f"<table><tr>{head}</tr>{rows}</table>"


def _paired_html(paired: list[dict]) -> str:
    if not paired:
        return ""
    return "<h2>Each group minus ECM, per seed (same noise)</h2>" + _html_table(
        VS_REFERENCE_HEADER, [vs_reference_cells(e) for e in paired]
    )


def write_report(
    path: Path,
    title: str,
    command: str,
    rows: list[dict],
    summary: dict,
    paired: list[dict] | None = None,
    plotly_js: str | None = None,
) -> None:
    """report.html: plotly.js embedded (self-contained, about 4.6 MB), or loaded from the URL
    ``plotly_js`` (one shared copy for the studies committed under docs/)."""
    metrics = metric_names(summary)
    delays = [m for m in metrics if m.startswith("time_to_identify_")]
    figs = [_belief_figure(rows)]
    km = survival_figure(rows)
    if km is not None:
        figs.append(km)
    if delays:
        figs.append(_box_figure(rows, delays, "Time to identification per seed", "cycles"))
    gaps: list[str] = [
        m for m in ("mean_economic_gap", "common_window_economic_gap", "horizon_mean_economic_gap") if m in metrics
    ]
    figs.append(_box_figure(rows, gaps, "Economic gap to the plant optimum per seed", "phi_true - phi* per cycle"))
    if any("total_production" in r["metrics"] for r in rows):
        figs.append(_box_figure(rows, ["total_production"], "Total production per seed", "production"))
    figs += trade_off_figures(rows)
    vs_ecm_html = _paired_html(paired_against_reference(rows))
    head = "".join(f"<th>{html.escape(g)}</th>" for g in summary)
    body = "".join(
        f"<tr><td title='{html.escape(describe(m))}'>{html.escape(m)}</td>"
        + "".join(f"<td>{html.escape(fmt(summary[g][m]) if m in summary[g] else '-')}</td>" for g in summary)
        + "</tr>"
        for m in metrics
    )
    parts = [
        pio.to_html(f, include_plotlyjs=(plotly_js or True) if i == 0 else False, full_html=False)
        for i, f in enumerate(figs)
    ]
    paired_html = ""
    if paired:
        paired_html = (
            "<h2>Paired comparisons (b − a per seed, same noise)</h2><p>95 % intervals of the mean "
            "difference (Student t and BCa bootstrap) and the Wilcoxon signed-rank p-value; censored "
            "times rank after every observed one.</p>" + _html_table(PAIRED_HEADER, [paired_cells(e) for e in paired])
        )
    legend = "".join(f"<li><b>{html.escape(m)}</b>: {html.escape(describe(m))}</li>" for m in metrics)
    path.write_text(f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>{html.escape(title)}</title><style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #999;padding:4px 8px;text-align:right}}td:first-child{{text-align:left}}</style></head>
<body><h1>{html.escape(title)}</h1><p><code>{html.escape(command)}</code></p>
<h2>Descriptive (unpaired)</h2>
<p>Mean ± 95 % confidence half-width over seeds; (n/N) when a metric is defined in n of N runs; times to an
event: Kaplan-Meier median [95 % interval] (events/runs).</p>
<table><tr><th>metric</th>{head}</tr>{body}</table><ul>{legend}</ul>{paired_html}{vs_ecm_html}{"".join(parts)}</body></html>
""")


def write_outputs(out_dir: Path, title: str, command: str, rows: list[dict], plotly_js: str | None = None) -> dict:
    """Write metrics.csv, summary.json (``groups``: the aggregate, ``paired``: the paired comparisons),
    summary.md and report.html (plotly.js from the URL ``plotly_js``, else embedded); return the aggregate."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = aggregate(rows)
    paired = paired_table(rows)
    write_csv(out_dir / "metrics.csv", rows)
    (out_dir / "summary.json").write_text(json.dumps(sanitize({"groups": summary, "paired": paired}), indent=1))
    (out_dir / "summary.md").write_text(summary_markdown(rows, summary, paired))
    write_report(out_dir / "report.html", title, command, rows, summary, paired, plotly_js)
    vs_ecm = paired_against_reference(rows)
    if vs_ecm:
        (out_dir / "paired.md").write_text(against_reference_markdown(vs_ecm))
        write_table(out_dir / "paired.csv", vs_ecm)
    if len(summary) > 1:
        write_table(out_dir / "pareto.csv", [pareto_row(p) for p in pareto_points(rows)])
    return summary


def write_table(path: Path, entries: list[dict]) -> None:
    """A CSV of flat dicts (the keys of the first)."""
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(entries[0]))
        w.writeheader()
        w.writerows(entries)


def pareto_row(point: dict) -> dict:
    """A Pareto point as a flat CSV row: value and spread (half-width, or runs that held) per metric."""
    out = {"group": point["group"], "label": point["label"], "alpha": point["alpha"]}
    for key, value in point.items():
        if isinstance(value, tuple):
            out[key], out[f"{key}_spread"] = value
    out["seeds"] = len(point["seeds"])
    return out
