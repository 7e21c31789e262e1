"""docs/results.md from the stored outputs of ``idopt evidence`` (one command: ``idopt results``).

Everything here is read from the CSVs and JSON files the pipeline stored (``metrics.csv``,
``ablation.csv``, ``walk.json``, ``timing.json``), so the document can be regenerated from the
committed copies in ``docs/results/`` without rerunning a study. Figures are written as
interactive HTML and, with Chromium and kaleido (>= 1), as PNG beside them.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import plotly.graph_objects as go
from plotly.subplots import make_subplots

from idopt import __version__
from idopt.study.ablation_report import ablation_markdown, confound_markdown
from idopt.study.metrics import aggregate
from idopt.study.report import (
    COLORS,
    fmt,
    markdown_table,
    metric_names,
    paired_cells,
    paired_markdown,
    survival_figure,
    survival_markdown,
)
from idopt.study.statistics import (
    PairedComparison,
    compare,
    fmt_interval,
    fmt_p,
    paired_table,
    survival_of,
)

#: the section "When does exploring pay?", relative to the docs folder: docs/scripts/tradeoff.py writes it
EXPLORING_SECTION = "studies/exploring.md"


# -- reading stored outputs -------------------------------------------------------------------


def _value(text: str):
    if text in ("None", "nan"):
        return math.nan
    try:
        return float(text)
    except ValueError:
        return text


def read_metrics_csv(path: Path) -> list[dict]:
    """Rows of a study's metrics.csv as the study made them (group, algorithm, seed, sweep_value, metrics)."""
    with path.open() as fh:
        reader = csv.DictReader(fh)
        fixed = {"group", "algorithm", "seed", "sweep_value"}
        rows = []
        for rec in reader:
            metrics = {k: _value(v) for k, v in rec.items() if k not in fixed and v != ""}
            rows.append(
                {
                    "group": rec["group"],
                    "algorithm": rec["algorithm"],
                    "seed": int(rec["seed"]),
                    "sweep_value": json.loads(rec["sweep_value"]),
                    "metrics": metrics,
                }
            )
    return rows


def read_ablation_csv(path: Path) -> list[dict]:
    with path.open() as fh:
        fixed = {"group", "algorithm", "step", "setting", "stream", "seed"}
        rows = []
        for rec in csv.DictReader(fh):
            metrics = {k: _value(v) for k, v in rec.items() if k not in fixed and v != ""}
            rows.append(
                {
                    "group": rec["group"],
                    "algorithm": rec["algorithm"],
                    "seed": int(rec["seed"]),
                    "sweep_value": {"key": rec["step"], "setting": rec["setting"], "stream": rec["stream"]},
                    "metrics": metrics,
                }
            )
    return rows


@dataclass
class Job:
    name: str
    folder: Path
    rows: list[dict]
    timing: dict
    walk: dict | None = None


def load_job(evidence: Path, name: str) -> Job | None:
    folder = evidence / name
    timing = json.loads((folder / "timing.json").read_text()) if (folder / "timing.json").is_file() else {}
    if (folder / "ablation.csv").is_file():
        return Job(
            name,
            folder,
            read_ablation_csv(folder / "ablation.csv"),
            timing,
            json.loads((folder / "walk.json").read_text()),
        )
    if (folder / "metrics.csv").is_file():
        return Job(name, folder, read_metrics_csv(folder / "metrics.csv"), timing)
    return None


# -- figures ----------------------------------------------------------------------------------


class Figures:
    """Writes each figure as ``<name>.html`` (interactive) and ``<name>.png`` (static, kaleido + Chromium)."""

    def __init__(self, folder: Path, png: bool):
        self.folder = folder
        self.png = png
        folder.mkdir(parents=True, exist_ok=True)

    def save(self, fig: go.Figure, name: str, width: int = 1000) -> str:
        # one plotly.min.js beside the figures (offline, and not a copy per figure)
        fig.write_html(self.folder / f"{name}.html", include_plotlyjs="directory", full_html=True)
        link = f"results/{name}.html"
        if self.png:
            height = int(fig.layout.height or 500)
            fig.write_image(self.folder / f"{name}.png", width=width, height=height, scale=1)
            return f"![{name}](results/{name}.png) ([interactive]({link}))"
        return f"[{name} (interactive)]({link})"


def ablation_figure(job: Job, metric: str, title: str, unit: str) -> go.Figure:
    """Per algorithm, the metric at each step: every seed (dots), its median (line), the recorded run (x)."""
    walk = job.walk or {"steps": []}
    algs = list(dict.fromkeys(r["algorithm"] for r in job.rows))
    fig = make_subplots(rows=len(algs), cols=1, subplot_titles=algs, vertical_spacing=0.12)
    for ai, alg in enumerate(algs, start=1):
        keys = [
            s["key"]
            for s in walk["steps"]
            if any(r["group"] in (f"{alg} | {s['key']}", f"{alg} | {s['key']} | recorded") for r in job.rows)
        ]
        for stream, symbol, color in (("seeds", "circle", COLORS[0]), ("recorded", "x", COLORS[5])):
            xs, ys = [], []
            for k in keys:
                group = f"{alg} | {k}" if stream == "seeds" else f"{alg} | {k} | recorded"
                for r in job.rows:
                    v = r["metrics"].get(metric)
                    if r["group"] == group and isinstance(v, float) and not math.isnan(v):
                        xs.append(k)
                        ys.append(v)
            if xs:
                fig.add_trace(
                    go.Scatter(
                        x=xs,
                        y=ys,
                        mode="markers",
                        marker={
                            "symbol": symbol,
                            "color": color,
                            "size": 7 if stream == "seeds" else 11,
                            "opacity": 0.6 if stream == "seeds" else 1,
                        },
                        name="seeds" if stream == "seeds" else "recorded stream",
                        legendgroup=stream,
                        showlegend=ai == 1,
                    ),
                    row=ai,
                    col=1,
                )
        fig.update_xaxes(categoryorder="array", categoryarray=keys, row=ai, col=1)
        fig.update_yaxes(title_text=unit, row=ai, col=1)
    fig.update_layout(title=title, height=300 * len(algs) + 120)
    return fig


def forest_figure(entries: list[tuple[str, PairedComparison]], title: str, unit: str) -> go.Figure:
    """Paired mean differences with their bootstrap intervals, one line per comparison."""
    labels = [e[0] for e in entries]
    c = [e[1] for e in entries]
    fig = go.Figure(
        go.Scatter(
            x=[x.mean_diff for x in c],
            y=labels,
            mode="markers",
            marker={"size": 9, "color": COLORS[0]},
            error_x={
                "type": "data",
                "symmetric": False,
                "array": [(x.boot_high - x.mean_diff) if _ok(x.boot_high) else 0 for x in c],
                "arrayminus": [(x.mean_diff - x.boot_low) if _ok(x.boot_low) else 0 for x in c],
            },
            text=[f"p = {fmt_p(x.p_wilcoxon)}" for x in c],
            hovertemplate="%{y}: %{x:.3g} (%{text})<extra></extra>",
        )
    )
    fig.add_vline(x=0, line_dash="dot")
    fig.update_layout(title=title, xaxis_title=unit, height=140 + 40 * len(entries), margin={"l": 320})
    return fig


def _ok(v) -> bool:
    return v is not None and not (isinstance(v, float) and math.isnan(v))


# -- claims -----------------------------------------------------------------------------------


@dataclass
class Claim:
    section: str
    text: str
    verdict: str
    number: str
    figure: str


def _rows(job: Job | None, group: str) -> list[dict]:
    return [] if job is None else [r for r in job.rows if r["group"] == group]


def _paired_text(c: PairedComparison, digits: int = 3, relative: bool = False) -> str:
    """``relative``: also the mean difference as a percentage of a's mean (for economic claims)."""
    if c.n == 0:
        return "no pairs"
    share = (
        f" ({100 * c.mean_diff / abs(c.mean_a):+.2g} % of a's mean)"
        if relative and _ok(c.mean_a) and c.mean_a != 0
        else ""
    )
    return (
        f"b − a = {c.mean_diff:.{digits}g}{share} {fmt_interval(c.boot_low, c.boot_high, digits)}, "
        f"Wilcoxon p {fmt_p(c.p_wilcoxon)}, {c.n} seeds"
    )


#: the fewest non-zero paired differences whose exact two-sided Wilcoxon p can fall below 0.05 (n = 6: 2/64)
MIN_PAIRS_FOR_SIGNIFICANCE = 6


def better(c: PairedComparison, lower_is_better: bool) -> str:
    """'holds' when b beats a significantly (p < 0.05) in the claimed direction."""
    if c.n == 0:
        return "not measured"
    if c.ties == c.n:
        return "does not hold (identical at every seed)"
    direction = c.b_lower > c.b_higher if lower_is_better else c.b_higher > c.b_lower
    if c.p_wilcoxon < 0.05 and direction:
        return "holds"
    if c.p_wilcoxon < 0.05:
        return "does not hold (the opposite is significant)"
    if c.n - c.ties < MIN_PAIRS_FOR_SIGNIFICANCE:
        return f"undecided ({c.n - c.ties} non-zero paired differences cannot reach p < 0.05)"
    return f"does not hold (no significant paired difference over {c.n} seeds)"


def same(c: PairedComparison, scale: float, tolerance: float = 0.1) -> str:
    """'holds' when the paired 95 % interval lies within +-tolerance of ``scale`` (equivalence)."""
    if c.n == 0:
        return "not measured"
    if _ok(c.boot_low) and _ok(c.boot_high) and max(abs(c.boot_low), abs(c.boot_high)) <= tolerance * abs(scale):
        return "holds"
    if c.p_wilcoxon < 0.05:
        return "does not hold (significant paired difference)"
    return "undecided (no significant difference, interval wider than ±10 %)"


def claims(jobs: dict[str, Job | None], fig: dict[str, str]) -> list[Claim]:
    out: list[Claim] = []
    for table, label in (("cstr_code", "code's model table"), ("cstr_table1", "paper's Table 1")):
        job = jobs.get(table)
        if job is None:
            continue
        base, ecm, jsdr = _rows(job, "baseline"), _rows(job, "ecm"), _rows(job, "jsdr")
        c = compare(base, ecm, "fraction_correct_after_settle")
        km_b, km_e = survival_of(base, "held_from_cycle"), survival_of(ecm, "held_from_cycle")
        out.append(
            Claim(
                "6.1.3",
                f"ECM and JSDR significantly improve model selection over the baseline ({label})",
                better(c, lower_is_better=False),
                f"fraction correct after cycle 20, ECM − baseline: {_paired_text(c)}; M13 held by "
                f"{km_e.events}/{km_e.n} ECM runs vs {km_b.events}/{km_b.n} baseline runs",
                fig.get(f"km_{table}", ""),
            )
        )
        g = compare(base, ecm, "mean_economic_gap")
        out.append(
            Claim(
                "6.1.2",
                f"ECM's F1 does not deviate significantly from the baseline's ({label})",
                same(g, statistics_mean(base, "mean_economic_gap")),
                f"mean economic gap, ECM − baseline: {_paired_text(g, relative=True)}",
                fig.get(f"km_{table}", ""),
            )
        )
        j = compare(ecm, jsdr, "fraction_correct_after_settle")
        out.append(
            Claim(
                "6.1.2",
                f"JSDR's exploration improves identification beyond ECM ({label})",
                better(j, lower_is_better=False),
                f"fraction correct after 20, JSDR − ECM: {_paired_text(j)}",
                fig.get(f"km_{table}", ""),
            )
        )
        out.append(
            Claim(
                "6.1.2",
                f"ECM identifies the best model (M13) after a number of iterations ({label})",
                "holds" if km_e.events * 2 > km_e.n else "does not hold (most runs never hold M13)",
                f"KM median cycle from which M13 is held: {_km(km_e)}",
                fig.get(f"km_{table}", ""),
            )
        )
    code, t1 = jobs.get("cstr_code"), jobs.get("cstr_table1")
    if code is not None and t1 is not None:
        c = compare(_rows(code, "ecm"), _rows(t1, "ecm"), "fraction_correct_after_settle")
        verdict = same(c, statistics_mean(_rows(code, "ecm"), "fraction_correct_after_settle"))
        if verdict.startswith("does not hold"):
            verdict = "does not hold: it depends on the model table"
        km_c, km_t = (
            survival_of(_rows(code, "ecm"), "held_from_cycle"),
            survival_of(_rows(t1, "ecm"), "held_from_cycle"),
        )
        out.append(
            Claim(
                "6.1, Table 1",
                "the CSTR result does not depend on which model table is used (the paper's Table 1 or the code's)",
                verdict,
                f"ECM fraction correct after 20, Table 1 − code: {_paired_text(c)}; ECM holds M13 from "
                f"(KM median) {_km(km_t)} with Table 1, {_km(km_c)} with the code's table",
                fig.get("km_cstr_table1", ""),
            )
        )
    head = jobs.get("subsea_headline")
    if head is not None:
        base, ecm, jsdr = _rows(head, "baseline"), _rows(head, "ecm"), _rows(head, "jsdr")
        c = compare(base, ecm, "label_false_identifications")
        out.append(
            Claim(
                "6.2.2",
                "ECM is superior to the baseline on D1: no chattering between H and D1",
                better(c, lower_is_better=True),
                f"false identifications, ECM − baseline: {_paired_text(c)}",
                fig.get("km_subsea_headline", ""),
            )
        )
        d1 = compare(base, ecm, "label_delay_D1")
        out.append(
            Claim(
                "6.2.2",
                "ECM identifies D1 sooner than the baseline",
                better(d1, lower_is_better=True),
                f"delay to D1, ECM − baseline: {_paired_text(d1)}",
                fig.get("km_subsea_headline", ""),
            )
        )
        prem = {
            a: [r["metrics"].get("premature_shutdown") for r in _rows(head, a)] for a in ("baseline", "ecm", "jsdr")
        }
        counts = {a: (int(sum(v for v in vs if _ok(v))), sum(1 for v in vs if _ok(v))) for a, vs in prem.items()}
        jsdr_only = counts["jsdr"][0] == 0 and counts["baseline"][0] > 0 and counts["ecm"][0] > 0
        weights = {a: statistics_mean(_rows(head, a), "shutdown_plant_weight") for a in prem}
        shut = {a: survival_of(_rows(head, a), "shutdown_cycle") for a in prem}
        out.append(
            Claim(
                "6.2.2",
                "the baseline and ECM shut down prematurely, JSDR does not (paper method)",
                "holds" if jsdr_only else "does not hold",
                "premature shutdowns (plant D2 weight < 0.5): "
                + ", ".join(f"{a} {k}/{n}" for a, (k, n) in counts.items())
                + "; KM median shutdown cycle and "
                "mean plant D2 weight then: "
                + ", ".join(f"{a} {_num(shut[a].median)} at {weights[a]:.2f}" for a in prem),
                fig.get("km_subsea_headline", ""),
            )
        )
        d2 = compare(ecm, jsdr, "label_delay_D2")
        out.append(
            Claim(
                "6.2.2",
                "JSDR identifies D2 less conservatively than ECM",
                better(d2, lower_is_better=True),
                f"delay to D2, JSDR − ECM: {_paired_text(d2)}",
                fig.get("km_subsea_headline", ""),
            )
        )
        g = compare(base, ecm, "mean_economic_gap")
        out.append(
            Claim(
                "6.2.2",
                "the economic performance of ECM is nearly identical to the baseline's",
                same(g, statistics_mean(base, "mean_economic_gap")),
                f"mean economic gap, ECM − baseline: {_paired_text(g, relative=True)}",
                fig.get("km_subsea_headline", ""),
            )
        )
        gj = compare(ecm, jsdr, "mean_economic_gap")
        out.append(
            Claim(
                "6.2.2",
                "JSDR's identification comes with a penalty to the economic performance",
                better(gj, lower_is_better=False),
                f"mean economic gap, JSDR − ECM: {_paired_text(gj, relative=True)}",
                fig.get("km_subsea_headline", ""),
            )
        )
    abl = jobs.get("ablation_subsea")
    if abl is not None:
        jsdr_stream = {
            "baseline": "jsdr_run_settings | recorded subsea_jsdr_recorded",
            "ecm": "jsdr_run_settings | recorded subsea_jsdr_recorded",
            "jsdr": "as_coded | recorded",
        }
        rec = {
            a: next((r["metrics"].get("shutdown_cycle") for r in abl.rows if r["group"] == f"{a} | {g}"), math.nan)
            for a, g in jsdr_stream.items()
        }
        ecm_own = next(
            (
                r["metrics"].get("shutdown_cycle")
                for r in abl.rows
                if r["group"] == "ecm | ecm_run_settings | recorded subsea_recorded"
            ),
            math.nan,
        )
        ecm_weight = next(
            (
                r["metrics"].get("shutdown_plant_weight")
                for r in abl.rows
                if r["group"] == "ecm | ecm_run_settings | recorded subsea_recorded"
            ),
            math.nan,
        )
        jsdr_own = next(
            (
                r["metrics"].get("shutdown_cycle")
                for r in abl.rows
                if r["group"] == "jsdr | ecm_run_settings | recorded subsea_recorded"
            ),
            math.nan,
        )
        verdict = (
            "does not hold: it is the settings"
            if _ok(rec["ecm"]) and _ok(rec["jsdr"]) and rec["ecm"] == rec["jsdr"]
            else "see the table"
        )
        out.append(
            Claim(
                "6.2.2, Fig. 9",
                "JSDR avoids the premature shutdown that ECM makes (as the paper ran them)",
                verdict,
                f"as_coded, the JSDR runs' settings and stream: ECM shuts down at "
                f"{_num(rec['ecm'])}, JSDR α = 0.95 at {_num(rec['jsdr'])}, baseline at "
                f"{_num(rec['baseline'])}; with the ECM run's settings and stream: ECM {_num(ecm_own)}, "
                f"JSDR {_num(jsdr_own)}; the plant's D2 weight at ECM's shutdown there: "
                f"{_num(ecm_weight)} (premature only if < 0.5)",
                fig.get("ablation_subsea", ""),
            )
        )
    mp = jobs.get("sensitivity_markov_p")
    if mp is not None:
        values = []
        for g in dict.fromkeys(r["group"] for r in mp.rows):
            km = survival_of(_rows(mp, g), "label_delay_D2")
            values.append(f"{g.split('=')[-1]}: D2 in {km.events}/{km.n}")
        out.append(
            Claim(
                "5, Eq. 10",
                "the belief update of Eq. 10 identifies the degraded states",
                "depends on the transition probability p",
                "; ".join(values),
                fig.get("sensitivity_markov_p", ""),
            )
        )
    return out


def statistics_mean(rows: list[dict], metric: str) -> float:
    vals = [r["metrics"].get(metric) for r in rows]
    vals = [v for v in vals if _ok(v)]
    return sum(vals) / len(vals) if vals else math.nan


def _num(v) -> str:
    return f"{v:.4g}" if _ok(v) else "none"


def _km(km) -> str:
    med = "not reached" if not _ok(km.median) else f"{km.median:.3g}"
    lo = "-" if not _ok(km.median_low) else f"{km.median_low:.3g}"
    hi = "n.r." if not _ok(km.median_high) else f"{km.median_high:.3g}"
    return f"{med} [{lo}, {hi}] ({km.events}/{km.n} runs)"


# -- sensitivity tables -----------------------------------------------------------------------

SENSITIVITY_METRICS = {
    "subsea": (
        ("label_delay_D1", "D1 delay"),
        ("label_delay_D2", "D2 delay"),
        ("shutdown_cycle", "shutdown"),
        ("premature_shutdown", "premature"),
        ("label_false_identifications", "false ids"),
        ("mean_economic_gap", "gap"),
    ),
    "cstr": (
        ("held_from_cycle", "M13 held from"),
        ("fraction_correct_after_settle", "correct after 20"),
        ("mean_economic_gap", "gap"),
    ),
}


def sensitivity_markdown(job: Job) -> str:
    case = "cstr" if job.name.startswith("sensitivity_cstr") else "subsea"
    metrics = SENSITIVITY_METRICS[case]
    groups = list(dict.fromkeys(r["group"] for r in job.rows))
    summary = aggregate(job.rows)
    effect = metrics[0][0] if case == "cstr" else "label_delay_D2"
    header = ["value", *[h for _, h in metrics], f"Δ {effect} vs {groups[0].split(' ', 1)[-1]}", "Δ gap vs the same"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for g in groups:
        cells = [g.split(" ", 1)[-1]]
        for m, _ in metrics:
            stat = summary[g].get(m)
            if stat is None:
                cells.append("-")
            elif m == "premature_shutdown":
                cells.append(f"{round(stat['mean'] * stat['n'])}/{stat['n']}" if stat["n"] else "-")
            else:
                cells.append(fmt(stat, 3))
        if g == groups[0]:
            cells += ["-", "-"]
        else:
            for m in (effect, "mean_economic_gap"):
                c = compare(_rows(job, groups[0]), _rows(job, g), m)
                if c.n == 0:
                    cells.append("-")
                elif not _ok(c.mean_diff):  # censored on one side: only the rank test is defined
                    cells.append(f"censored runs ranked last, p {fmt_p(c.p_wilcoxon)}")
                else:
                    cells.append(
                        f"{_num(c.mean_diff)} {fmt_interval(c.boot_low, c.boot_high)}, p {fmt_p(c.p_wilcoxon)}"
                    )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# -- the document -----------------------------------------------------------------------------


def _timing_table(jobs: dict[str, Job | None]) -> str:
    lines = ["| job | command | runs | wall-clock | processes |", "|---|---|---|---|---|"]
    for name, job in jobs.items():
        if job is None or not job.timing:
            continue
        t = job.timing
        lines.append(
            f"| {name} | `{t.get('command', '')}` | {t.get('runs')} | {t.get('seconds')} s | {t.get('workers')} |"
        )
    return "\n".join(lines) + "\n"


def _run_section(jobs: dict[str, Job | None]) -> str:
    """The seeds each job ran, the command of the full run and its time extrapolated from this run's."""
    from idopt.study.evidence import FULL_COMMAND, FULL_SEEDS, JOBS, job_tasks

    lines = [
        "| job | seeds | runs | full run: seeds | full run: runs | measured process-s per run | "
        "full run: s on one process (extrapolated) |",
        "|---|---|---|---|---|---|---|",
    ]
    total = 0.0
    missing, short = [], []
    for spec in JOBS:
        job = jobs.get(spec.name)
        full_n = FULL_SEEDS[spec.seeds]
        full_runs = job_tasks(spec, full_n)
        t = job.timing if job is not None else {}
        if not t or not t.get("run_now"):
            missing.append(spec.name)
            lines.append(f"| {spec.name} | not run | - | {full_n} | {full_runs} | - | - |")
            continue
        if t.get("seeds") != full_n:
            short.append(spec.name)
        # process-seconds: a job measured on N processes took about N times its wall-clock of one
        per_run = t["seconds"] * int(t.get("workers") or 1) / t["run_now"]
        total += per_run * full_runs
        lines.append(
            f"| {spec.name} | {t.get('seeds')} | {t.get('runs')} | {full_n} | {full_runs} | {per_run:.1f} | "
            f"{per_run * full_runs:.0f} |"
        )
    note = f"Jobs not in this run (no time to extrapolate from): {', '.join(missing)}. " if missing else ""
    extent = (
        "**These outputs are that full run**: every job ran its full seed count. "
        if not missing and not short
        else "The numbers below come from the seed counts in the *seeds* column, not the full run's. "
    )
    return (
        "The full run issue 13 asks for (ablations and CSTR studies on 20 seeds, the subsea headline on 50, "
        "each sensitivity sweep on 10) is one command:\n\n"
        f"```bash\n{FULL_COMMAND}\n```\n\n"
        f"{extent}Its time on one process, from this run's measured process-seconds per run (wall-clock × "
        f"processes ÷ runs, on a 2-core machine shared with other work): about **{total / 3600:.1f} h** for "
        f"the jobs measured. {note}"
        "Where few seeds cannot reach p < 0.05 a verdict says so.\n\n" + "\n".join(lines) + "\n"
    )


def _copy_outputs(job: Job, dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    for name in (
        "metrics.csv",
        "summary.md",
        "summary.json",
        "ablation.csv",
        "ablation.md",
        "walk.json",
        "timing.json",
    ):
        src = job.folder / name
        if src.is_file() and src.resolve() != (dest / name).resolve():
            shutil.copyfile(src, dest / name)


def write_results(evidence: Path, docs: Path, png: bool = True) -> Path:
    """Write ``docs/results.md``, its figures (``docs/results/*.png``, ``*.html``) and copies of the
    stored summaries and CSVs (``docs/results/<job>/``); returns the path of results.md."""
    from idopt.study.evidence import JOBS

    jobs = {j.name: load_job(evidence, j.name) for j in JOBS}
    titles = {j.name: j.title for j in JOBS}
    figures = Figures(docs / "results", png)
    fig: dict[str, str] = {}
    for name in ("ablation_subsea", "ablation_cstr"):
        job = jobs.get(name)
        if job is not None:
            metric, unit = (
                ("shutdown_cycle", "shutdown cycle")
                if name.endswith("subsea")
                else ("fraction_correct_after_settle", "fraction correct after cycle 20")
            )
            fig[name] = figures.save(ablation_figure(job, metric, titles[name], unit), name)
    for name in ("cstr_code", "cstr_table1", "subsea_headline"):
        job = jobs.get(name)
        if job is not None:
            km = survival_figure(job.rows)
            if km is not None:
                km.update_layout(title=f"{titles[name]}: Kaplan-Meier")
                fig[f"km_{name}"] = figures.save(km, f"km_{name}")
    head = jobs.get("subsea_headline")
    if head is not None:
        entries = []
        for a, b in (("baseline", "ecm"), ("baseline", "jsdr"), ("ecm", "jsdr")):
            entries.append((f"{b} − {a}", compare(_rows(head, a), _rows(head, b), "mean_economic_gap")))
        fig["paired_subsea_gap"] = figures.save(
            forest_figure(
                entries, "Subsea, paper method: paired difference of the mean economic gap", "gap difference"
            ),
            "paired_subsea_gap",
        )
    mp = jobs.get("sensitivity_markov_p")
    if mp is not None:
        km = survival_figure(mp.rows)
        if km is not None:
            fig["sensitivity_markov_p"] = figures.save(km, "sensitivity_markov_p")

    out: list[str] = [
        "# Results: what holds of the paper's claims\n\n",
        "Whether exploring to identify pays (JSDR's trade-off curves, the value-of-information rule, issue 12) "
        "is in [exploration.md](exploration.md).\n\n",
        "Generated by `idopt results` from the outputs `idopt evidence` stored (copies of every summary and "
        "CSV are in [results/](results/); the runs themselves, one JSON file each, stay in the evidence folder, "
        f"`out/evidence/<job>/runs/` by default, outside git); idopt {__version__}. Every comparison is "
        "**paired**: all "
        "algorithms and settings see the same noise at a seed, so the statistic is the per-seed difference "
        "b − a, its mean with a 95 % BCa bootstrap interval, and the two-sided Wilcoxon signed-rank p. "
        "Unpaired means ± 95 % t half-widths are descriptive only. Times to an event are Kaplan-Meier "
        "medians [95 % interval] with the runs that never reach the event censored at the end of their "
        "operation. A premature shutdown is one while the plant's true D2 weight (`truth.health`) is below 0.5.\n\n",
        "## How these numbers were made\n\n",
        _run_section(jobs),
        "\n",
        _timing_table(jobs),
        "\n",
        "## The paper's claims\n\n",
        "| section | claim | verdict | number | figure |\n|---|---|---|---|---|\n",
    ]
    for c in claims(jobs, fig):
        out.append(f"| {c.section} | {c.text} | **{c.verdict}** | {c.number} | {c.figure} |\n")
    out.append(
        "\nVerdict rules: an improvement claim *holds* when the paired Wilcoxon p < 0.05 in the claimed "
        "direction; a 'no difference' claim holds when the paired 95 % interval lies within ±10 % of the "
        "baseline's mean.\n\n"
    )
    abl = jobs.get("ablation_subsea")
    if abl is not None:
        out += [
            "## The subsea settings confound\n\n",
            confound_markdown(abl.rows, abl.walk or {}),
            "\n",
            fig.get("ablation_subsea", ""),
            "\n\n",
        ]
    for name in ("ablation_subsea", "ablation_cstr"):
        job = jobs.get(name)
        if job is not None:
            out += [f"## Ablation: {titles[name]}\n\n", f"`{job.timing.get('command', '')}`\n\n"]
            if not (job.walk or {}).get("seeds"):
                out.append(
                    "_This run has the recorded streams only (no seeded runs): each cell is one run on "
                    "the original noise, so a step's effect is one difference, not a paired statistic over "
                    "seeds. The full run adds the seeded columns._\n\n"
                )
            out += [ablation_markdown(job.rows, job.walk or {}), "\n", fig.get(name, ""), "\n\n"]
    for name in ("cstr_code", "cstr_table1", "subsea_headline"):
        job = jobs.get(name)
        if job is None:
            continue
        summary = aggregate(job.rows)
        out += [
            f"## {titles[name]}\n\n",
            f"`{job.timing.get('command', '')}`\n\n",
            f"Descriptive (the document's key metrics; all {len(metric_names(summary))} are in "
            f"[results/{name}/summary.md](results/{name}/summary.md)):\n\n",
            markdown_table(summary, descriptive_metrics(summary)),
            "\nKaplan-Meier:\n\n",
            survival_markdown(job.rows),
            "\nPaired:\n\n",
            paired_markdown(_key_pairs(job.rows)),
            "\n",
            fig.get(f"km_{name}", ""),
            "\n\n",
        ]
        if name == "subsea_headline":
            out += [fig.get("paired_subsea_gap", ""), "\n\n"]
    code, table1 = jobs.get("cstr_code"), jobs.get("cstr_table1")
    if code is not None and table1 is not None:
        out += [
            "## CSTR: the paper's Table 1 against the code's table (same seeds)\n\n",
            _table_pairs(code, table1),
            "\n",
        ]
    sens = [(j, job) for j in JOBS if j.name.startswith("sensitivity_") and (job := jobs.get(j.name)) is not None]
    if sens:
        out.append("## Sensitivity (ECM, paper method)\n\n")
        for j, job in sens:
            out += [f"### {j.title}\n\n", f"`{job.timing.get('command', '')}`\n\n", sensitivity_markdown(job), "\n"]
            if j.name == "sensitivity_markov_p":
                out += [fig.get("sensitivity_markov_p", ""), "\n\n"]
    out.append("## When does exploring pay?\n\n")
    section = docs / EXPLORING_SECTION
    out.append(
        section.read_text()
        if section.is_file()
        else f"_Not yet made here: `python docs/scripts/tradeoff.py` writes `{EXPLORING_SECTION}`._\n"
    )
    for name, job in jobs.items():
        if job is not None:
            _copy_outputs(job, docs / "results" / name)
    path = docs / "results.md"
    path.write_text("".join(out))
    return path


#: the metrics the document's paired tables show
KEY_METRICS = (
    "fraction_correct_after_settle",
    "held_from_cycle",
    "label_false_identifications",
    "label_delay_D1",
    "label_delay_D2",
    "shutdown_cycle",
    "premature_shutdown",
    "mean_economic_gap",
    "total_production",
)


def descriptive_metrics(summary: dict) -> list[str]:
    """The columns of a descriptive table: times to identify, the fractions correct and the key metrics."""
    keep = set(KEY_METRICS) | {"fraction_correct", "common_window_economic_gap", "lost_production"}
    return [m for m in metric_names(summary) if m in keep or m.startswith("time_to_identify_")]


def _key_pairs(rows: list[dict]) -> list[dict]:
    return [e for e in paired_table(rows) if e["metric"] in KEY_METRICS]


def _table_pairs(code: Job, table1: Job) -> str:
    entries = []
    for alg in ("baseline", "ecm", "jsdr"):
        for metric in ("fraction_correct_after_settle", "held_from_cycle", "mean_economic_gap"):
            c = compare(_rows(code, alg), _rows(table1, alg), metric)
            if c.n:
                entries.append({"a": f"{alg} (code)", "b": f"{alg} (Table 1)", "metric": metric, **c.as_dict()})
    return paired_markdown(entries)


__all__ = ["Figures", "paired_cells", "read_ablation_csv", "read_metrics_csv", "write_results"]
