"""Trade-off between identification and economics across a study's groups: the Pareto chart, the
saturation of the divergence per cycle, and paired differences against ECM over the same seeds
(:func:`idopt.study.statistics.compare`, the one paired comparison of every study table).

A fixed-alpha sweep (``--sweep jsdr.alpha=0,0.05,...,0.95``) traces the curve; ECM, the baseline
and any alpha rule (``--sweep`` values that are mappings, e.g. ``{rule: value_of_information}``)
are placed on it. Every group ran the same seeds with the same noise (common random numbers), so
differences are taken per seed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from idopt.study.metrics import mean_ci
from idopt.study.statistics import compare, fmt_interval, fmt_p

#: (metric, True if larger is better) on the identification axis of the Pareto chart
IDENTIFICATION = ("fraction_correct", True)
ECONOMICS = "mean_economic_gap"
REFERENCE = "ecm"
COLORS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#000000", "#F0E442")
MARKERS = {"ecm": "diamond", "baseline": "square"}


def _finite(v) -> bool:
    return v is not None and not (isinstance(v, float) and math.isnan(v))


def group_label(row: dict) -> str:
    """A short name of a row's group: the algorithm, ``alpha=0.05`` for a fixed alpha, or the rule
    (with its non-default settings) for an alpha mapping; other swept values as ``field=value``."""
    value = row.get("sweep_value")
    if value is None:
        return row["algorithm"]
    if isinstance(value, int | float) and not isinstance(value, bool) and "jsdr.alpha" in row["group"]:
        return f"alpha={value:g}"
    if isinstance(value, dict) and "rule" in value:
        extra = ", ".join(f"{k}={v}" for k, v in value.items() if k not in ("rule", "values"))
        return value["rule"] + (f" ({extra})" if extra else "")
    field = row["group"].split(" ", 1)[-1].split("=", 1)[0]
    return f"{row['algorithm']} {field.rsplit('.', 1)[-1]}={json.dumps(value)}"


def by_group(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(r["group"], []).append(r)
    return out


def fixed_alpha(rows: list[dict]) -> float | None:
    v = rows[0].get("sweep_value")
    return (
        float(v)
        if isinstance(v, int | float) and not isinstance(v, bool) and "jsdr.alpha" in rows[0]["group"]
        else None
    )


def median_not_reached(values: Sequence[float | None]) -> float:
    """Median with undefined values (the event never happened) counted as larger than any: the
    Kaplan-Meier median when every censored run is followed past every event. NaN if half or more
    never reach it."""
    v = [math.inf if x is None or not _finite(x) else float(x) for x in values]
    if not v:
        return math.nan
    med = float(np.median(v)) if np.sum(np.isinf(v)) * 2 < len(v) else math.inf
    return med if math.isfinite(med) else math.nan


def mean_t(values: Sequence[float | None]) -> tuple[float, float]:
    """Mean and 95 % t half-width of the defined values (:func:`idopt.study.metrics.mean_ci`)."""
    stat = mean_ci(list(values))
    return stat["mean"], stat["ci95"]


def time_metrics(rows: list[dict]) -> list[str]:
    """The time-to-identification metrics any row has, sorted by name."""
    return sorted({k for r in rows for k in r["metrics"] if k.startswith("time_to_identify_")})


def paired_against_reference(
    rows: list[dict], metrics: list[str] | None = None, reference: str = REFERENCE
) -> list[dict]:
    """Each group minus ECM (the reference) per seed on the trade-off's metrics: one entry per
    (group, metric), ``{"group", "label", "metric", **PairedComparison}`` (mean difference, BCa
    bootstrap interval, Wilcoxon p: :func:`idopt.study.statistics.compare`)."""
    groups = by_group(rows)
    ref = groups.get(reference)
    if ref is None:
        return []
    metrics = metrics or [ECONOMICS, IDENTIFICATION[0], *time_metrics(rows), "premature_shutdown", "exploration_cycles"]
    out = []
    for name, grows in groups.items():
        if name == reference:
            continue
        for metric in metrics:
            if any(metric in r["metrics"] for r in grows) and any(metric in r["metrics"] for r in ref):
                c = compare(ref, grows, metric)
                out.append({"group": name, "label": group_label(grows[0]), "metric": metric, **c.as_dict()})
    return out


PAIRED_HEADER = (
    "group",
    "metric",
    "mean (group − ECM)",
    "95 % CI (BCa bootstrap)",
    "Wilcoxon p",
    "seeds higher / lower / equal",
)


def paired_cells(e: dict) -> list[str]:
    """One entry of :func:`paired_against_reference` as table cells (see PAIRED_HEADER)."""
    return [
        e["label"],
        e["metric"],
        f"{e['mean_diff']:.3g}" if _finite(e["mean_diff"]) else "-",
        fmt_interval(e["boot_low"], e["boot_high"]),
        fmt_p(e["p_wilcoxon"]),
        f"{e['b_higher']} / {e['b_lower']} / {e['ties']} (n={e['n']})",
    ]


def paired_markdown(entries: list[dict]) -> str:
    if not entries:
        return ""
    lines = ["| " + " | ".join(PAIRED_HEADER) + " |", "|---" * len(PAIRED_HEADER) + "|"]
    lines += ["| " + " | ".join(paired_cells(e)) + " |" for e in entries]
    return "\n".join(lines) + "\n"


def pareto_points(rows: list[dict]) -> list[dict]:
    """Per group: label, alpha (fixed-alpha groups), the economic loss and each identification
    metric (mean with 95 % t half-width; times as the median with never-held runs not reached)."""
    out = []
    for name, grows in by_group(rows).items():
        point = {
            "group": name,
            "label": group_label(grows[0]),
            "alpha": fixed_alpha(grows),
            "algorithm": grows[0]["algorithm"],
            ECONOMICS: mean_t([r["metrics"].get(ECONOMICS) for r in grows]),
            "seeds": [r["seed"] for r in grows],
        }
        point[IDENTIFICATION[0]] = mean_t([r["metrics"].get(IDENTIFICATION[0]) for r in grows])
        for t in time_metrics(rows):
            vals = [r["metrics"].get(t) for r in grows]
            point[t] = (median_not_reached(vals), sum(_finite(v) for v in vals))
        out.append(point)
    return out


def front(points: list[tuple[float, float]], larger_better: bool) -> list[int]:
    """Indices of the non-dominated points (smaller x, and larger or smaller y as stated)."""
    keep = []
    for i, (x, y) in enumerate(points):
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        dominated = any(
            math.isfinite(x2)
            and math.isfinite(y2)
            and x2 <= x
            and (y2 >= y if larger_better else y2 <= y)
            and (x2 < x or y2 != y)
            for j, (x2, y2) in enumerate(points)
            if j != i
        )
        if not dominated:
            keep.append(i)
    return keep


def pareto_figure(rows: list[dict]) -> go.Figure:
    """Identification against economic loss: one panel per identification metric; every group's
    mean (times: median) and the per-seed runs faint; the fixed-alpha groups joined in alpha order,
    the non-dominated groups ringed."""
    points = pareto_points(rows)
    panels = [IDENTIFICATION[0], *time_metrics(rows)]
    fig = make_subplots(rows=1, cols=len(panels), subplot_titles=panels, horizontal_spacing=0.06)
    alpha_pts = sorted([p for p in points if p["alpha"] is not None], key=lambda p: p["alpha"])
    groups = by_group(rows)
    for col, metric in enumerate(panels, start=1):
        larger = metric == IDENTIFICATION[0]
        ys = [p[metric][0] for p in points]
        xs = [p[ECONOMICS][0] for p in points]
        if alpha_pts:
            fig.add_trace(
                go.Scatter(
                    x=[p[ECONOMICS][0] for p in alpha_pts],
                    y=[p[metric][0] for p in alpha_pts],
                    mode="lines+markers+text",
                    text=[f"{p['alpha']:g}" for p in alpha_pts],
                    textposition="top center",
                    line={"color": "#999999"},
                    marker={"size": 6, "color": "#999999"},
                    name="fixed alpha",
                    legendgroup="alpha",
                    showlegend=col == 1,
                ),
                row=1,
                col=col,
            )
        for i, p in enumerate(points):
            if p["alpha"] is not None:
                continue
            color = COLORS[i % len(COLORS)]
            grows = groups[p["group"]]
            fig.add_trace(
                go.Scatter(
                    x=[r["metrics"].get(ECONOMICS) for r in grows],
                    y=[r["metrics"].get(metric) for r in grows],
                    mode="markers",
                    marker={"size": 5, "color": color, "opacity": 0.25},
                    hoverinfo="skip",
                    legendgroup=p["label"],
                    showlegend=False,
                ),
                row=1,
                col=col,
            )
            err_x = p[ECONOMICS][1]
            err = p[metric][1] if larger else None
            fig.add_trace(
                go.Scatter(
                    x=[xs[i]],
                    y=[ys[i]],
                    mode="markers",
                    name=p["label"],
                    legendgroup=p["label"],
                    showlegend=col == 1,
                    marker={"size": 12, "color": color, "symbol": MARKERS.get(p["label"], "circle")},
                    error_x={"type": "data", "array": [err_x]} if _finite(err_x) else None,
                    error_y={"type": "data", "array": [err]} if larger and _finite(err) else None,
                ),
                row=1,
                col=col,
            )
        best = front(list(zip(xs, ys, strict=True)), larger)
        fig.add_trace(
            go.Scatter(
                x=[xs[i] for i in best],
                y=[ys[i] for i in best],
                mode="markers",
                marker={"size": 18, "color": "rgba(0,0,0,0)", "line": {"width": 1.5, "color": "black"}},
                name="non-dominated",
                legendgroup="front",
                showlegend=col == 1,
                hoverinfo="skip",
            ),
            row=1,
            col=col,
        )
        fig.update_xaxes(title_text="mean economic gap per cycle (phi - phi*)", row=1, col=col)
        fig.update_yaxes(
            title_text=(
                "fraction of cycles correct (mean ± 95 %)" if larger else "cycles, median (never held: not reached)"
            ),
            row=1,
            col=col,
        )
    fig.update_layout(
        title="Identification against economic loss (same seeds for every group)",
        height=480,
        width=max(700, 430 * len(panels)),
    )
    return fig


def paired_pareto_figure(rows: list[dict], reference: str = REFERENCE) -> go.Figure | None:
    """The same trade-off as differences from ECM per seed (common random numbers): mean and 95 %
    BCa bootstrap interval of (group - ECM) in economic gap and in fraction correct. Left of 0 is cheaper than
    ECM, above 0 identifies more; the seed-to-seed noise of the comparison is the interval."""
    groups = by_group(rows)
    if reference not in groups:
        return None
    ref = groups[reference]
    fig = go.Figure()
    fig.add_hline(y=0, line_color="#666666", line_width=1)
    fig.add_vline(x=0, line_color="#666666", line_width=1)
    pts = []
    for i, (name, grows) in enumerate(groups.items()):
        if name == reference:
            continue
        dx, dy = compare(ref, grows, ECONOMICS).as_dict(), compare(ref, grows, IDENTIFICATION[0]).as_dict()
        pts.append((fixed_alpha(grows), group_label(grows[0]), dx, dy, COLORS[i % len(COLORS)]))
    alpha_pts = sorted([p for p in pts if p[0] is not None], key=lambda p: float(p[0] or 0.0))
    if alpha_pts:
        fig.add_trace(
            go.Scatter(
                x=[p[2]["mean_diff"] for p in alpha_pts],
                y=[p[3]["mean_diff"] for p in alpha_pts],
                mode="lines+markers+text",
                text=[f"{p[0]:g}" for p in alpha_pts],
                textposition="top center",
                line={"color": "#999999"},
                name="fixed alpha",
                error_x={
                    "type": "data",
                    "symmetric": False,
                    "array": [p[2]["boot_high"] - p[2]["mean_diff"] for p in alpha_pts],
                    "arrayminus": [p[2]["mean_diff"] - p[2]["boot_low"] for p in alpha_pts],
                    "thickness": 0.8,
                    "color": "#bbbbbb",
                },
                error_y={
                    "type": "data",
                    "symmetric": False,
                    "array": [p[3]["boot_high"] - p[3]["mean_diff"] for p in alpha_pts],
                    "arrayminus": [p[3]["mean_diff"] - p[3]["boot_low"] for p in alpha_pts],
                    "thickness": 0.8,
                    "color": "#bbbbbb",
                },
            )
        )
    for alpha, label, dx, dy, color in pts:
        if alpha is not None:
            continue
        fig.add_trace(
            go.Scatter(
                x=[dx["mean_diff"]],
                y=[dy["mean_diff"]],
                mode="markers",
                name=label,
                marker={"size": 12, "color": color, "symbol": MARKERS.get(label, "circle")},
                error_x={
                    "type": "data",
                    "symmetric": False,
                    "array": [dx["boot_high"] - dx["mean_diff"]],
                    "arrayminus": [dx["mean_diff"] - dx["boot_low"]],
                },
                error_y={
                    "type": "data",
                    "symmetric": False,
                    "array": [dy["boot_high"] - dy["mean_diff"]],
                    "arrayminus": [dy["mean_diff"] - dy["boot_low"]],
                },
            )
        )
    fig.update_layout(
        title=f"Paired with ECM over {len(ref)} seeds: mean and 95 % BCa interval of (group - ECM)",
        xaxis_title="economic gap - ECM's (phi units per cycle; < 0: cheaper)",
        yaxis_title="fraction correct - ECM's (> 0: identifies more)",
        height=520,
        width=900,
    )
    return fig


def saturation_groups(rows: list[dict], limit: int = 8) -> list[str]:
    """The groups to draw per cycle: every group that is not a fixed alpha, and of the fixed
    alphas the first, the middle and the last."""
    groups = by_group(rows)
    fixed = [g for g, rs in groups.items() if fixed_alpha(rs) is not None]
    others = [g for g in groups if g not in fixed]
    picks = [fixed[i] for i in sorted({0, len(fixed) // 2, len(fixed) - 1})] if fixed else []
    return (others + picks)[:limit]


def saturation_figure(rows: list[dict]) -> go.Figure | None:
    """Per cycle, median over seeds: JS / H(rho) of the measurement at the applied input, and the
    KL between the plant's dominant model and its nearest rival there (log scale)."""
    if not any(r["trajectory"].get("saturation") for r in rows):
        return None
    groups = by_group(rows)
    fig = make_subplots(
        rows=2,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.08,
        subplot_titles=[
            "JS / H(rho) at the applied input (1: saturated)",
            "KL(dominant model || nearest rival) at the applied input, nats",
        ],
    )
    for i, name in enumerate(saturation_groups(rows)):
        grows = groups[name]
        color = COLORS[i % len(COLORS)]
        for row, key in ((1, "saturation"), (2, "neighbour_kl")):
            n = max(len(r["trajectory"].get(key) or []) for r in grows)
            series = np.full((len(grows), n), np.nan)
            for k, r in enumerate(grows):
                vals = [np.nan if v is None else v for v in (r["trajectory"].get(key) or [])]
                series[k, : len(vals)] = vals
            with np.errstate(all="ignore"):
                med = [float(np.nanmedian(col)) if np.any(np.isfinite(col)) else None for col in series.T]
            fig.add_trace(
                go.Scatter(
                    x=list(range(1, n + 1)),
                    y=med,
                    name=group_label(grows[0]),
                    line={"color": color},
                    legendgroup=name,
                    showlegend=row == 1,
                ),
                row=row,
                col=1,
            )
    fig.update_yaxes(range=[0, 1.05], row=1, col=1)
    fig.update_yaxes(type="log", row=2, col=1)
    fig.add_hline(y=1.0, line_dash="dot", row=2, col=1)
    fig.update_xaxes(title_text="SS cycle", row=2, col=1)
    fig.update_layout(
        title="Is there anything to explore for? Saturation of the divergence per cycle (median over seeds)", height=640
    )
    return fig


def trade_off_figures(rows: list[dict]) -> list[go.Figure]:
    """The figures a study report adds when its groups trade identification against economics."""
    figs: list[go.Figure] = []
    if len(by_group(rows)) > 1 and any(IDENTIFICATION[0] in r["metrics"] for r in rows):
        figs.append(pareto_figure(rows))
        paired_fig = paired_pareto_figure(rows)
        if paired_fig is not None:
            figs.append(paired_fig)
    sat = saturation_figure(rows)
    if sat is not None:
        figs.append(sat)
    return figs
