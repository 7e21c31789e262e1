"""The ablation's table: one row per (algorithm, step), recorded stream and seeds side by side,
each step's effect as a paired difference to the step before it (same seeds, same noise)."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

from idopt.files import reference_name
from idopt.scenario.loader import reference_dir
from idopt.study.report import csv_cell
from idopt.study.statistics import compare, fmt_interval, fmt_p, survival_of

#: metrics of the table per case: (metric, heading); times to an event get a KM median
TABLE_METRICS = {
    "subsea": (
        ("shutdown_cycle", "shutdown"),
        ("label_delay_D1", "D1 delay"),
        ("label_delay_D2", "D2 delay"),
        ("premature_shutdown", "premature"),
        ("mean_economic_gap", "gap"),
    ),
    "cstr": (
        ("held_from_cycle", "M13 held from"),
        ("fraction_correct_after_settle", "correct after 20"),
        ("mean_economic_gap", "gap"),
    ),
}
STREAM_NOTE = {
    "subsea": "baseline and ECM: the baseline's stream, as the paper's ECM run; JSDR: its own",
    "cstr": "the stream the recorded baseline and ECM runs share",
}
#: the metrics whose step-to-step change is tested
EFFECT_METRICS = {"subsea": ("shutdown_cycle", "mean_economic_gap"), "cstr": ("held_from_cycle", "mean_economic_gap")}


def _finite(v) -> bool:
    return v is not None and not (isinstance(v, float) and math.isnan(v))


def _num(v, digits: int = 4) -> str:
    return f"{v:.{digits}g}" if _finite(v) else "-"


def recorded_cell(row: dict | None, case: str) -> str:
    """The recorded-stream run in one cell: ``shutdown 160, D1 12, D2 9, plant D2 weight 2.3``."""
    if row is None:
        return "-"
    m = row["metrics"]
    if case == "subsea":
        parts = [
            f"shutdown {_num(m.get('shutdown_cycle'))}" if _finite(m.get("shutdown_cycle")) else "no shutdown",
            f"D1 +{_num(m.get('label_delay_D1'))}",
            f"D2 +{_num(m.get('label_delay_D2'))}",
        ]
        if _finite(m.get("shutdown_plant_weight")):
            parts.append(f"D2 weight {m['shutdown_plant_weight']:.2f}")
        return ", ".join(parts)
    return f"held from {_num(m.get('held_from_cycle'))}, correct {_num(m.get('fraction_correct_after_settle'), 2)}"


def seeded_cell(rows: list[dict], metric: str) -> str:
    if not rows:
        return "-"
    if metric in ("shutdown_cycle", "held_from_cycle") or metric.startswith("label_delay_"):
        km = survival_of(rows, metric)
        if km.n == 0:
            return "-"
        med = "n.r." if not _finite(km.median) else _num(km.median)
        return f"{med} ({km.events}/{km.n})"
    vals = [r["metrics"].get(metric) for r in rows]
    vals = [v for v in vals if _finite(v)]
    if not vals:
        return "-"
    if metric == "premature_shutdown":
        return f"{int(sum(vals))}/{len(vals)}"
    return _num(sum(vals) / len(vals), 3)


def effect_cell(prev: list[dict], cur: list[dict], metric: str) -> str:
    if not prev or not cur:
        return "-"
    c = compare(prev, cur, metric)
    if c.n == 0:
        return "-"
    if c.ties == c.n:
        return "0 at every seed"
    diff = _num(c.mean_diff, 3)
    interval = fmt_interval(c.boot_low, c.boot_high)
    return f"{diff} {interval if interval != '-' else '(no interval)'}, p {fmt_p(c.p_wilcoxon)}"


def ablation_rows(rows: list[dict], walk: dict) -> list[dict]:
    """The table as data: per algorithm and step, the recorded run and the seeded rows."""
    out = []
    for alg in dict.fromkeys(r["algorithm"] for r in rows):
        previous: list[dict] = []
        for step in walk["steps"]:
            seeded = [r for r in rows if r["group"] == f"{alg} | {step['key']}"]
            recorded = next((r for r in rows if r["group"] == f"{alg} | {step['key']} | recorded"), None)
            if not seeded and recorded is None:
                continue
            entry = {
                "algorithm": alg,
                "index": step["index"],
                "key": step["key"],
                "decision": step["decision"],
                "label": step["label"],
                "recorded": recorded,
                "seeded": seeded,
                "previous": previous,
            }
            out.append(entry)
            previous = seeded
    return out


def ablation_markdown(rows: list[dict], walk: dict) -> str:
    case = walk["case"]
    n = len(walk["seeds"])
    # the recorded streams only: no seeded columns
    metrics: tuple[tuple[str, str], ...] = TABLE_METRICS[case] if n else ()
    effects: tuple[str, ...] = EFFECT_METRICS[case] if n else ()
    header = (
        ["algorithm", "step (method.md #)", "recorded stream"]
        + [f"{h} ({n} seeds)" for _, h in metrics]
        + [f"Δ {e} vs previous step [95 % CI], Wilcoxon p" for e in effects]
    )
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for e in ablation_rows(rows, walk):
        cells = [
            e["algorithm"],
            f"{e['key']} ({e['decision']}): {e['label']}" if e["index"] else e["label"],
            recorded_cell(e["recorded"], case),
        ]
        cells += [seeded_cell(e["seeded"], m) for m, _ in metrics]
        cells += [effect_cell(e["previous"], e["seeded"], m) if e["index"] else "-" for m in effects]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def confound_markdown(rows: list[dict], walk: dict) -> str:
    """The settings of the paper's subsea runs x the recorded streams: each algorithm's shutdown cycle."""
    if not walk.get("settings"):
        return ""
    algs = list(dict.fromkeys(r["algorithm"] for r in rows))
    streams = sorted(
        {
            r["sweep_value"]["stream"]
            for r in rows
            if isinstance(r.get("sweep_value"), dict)
            and r["sweep_value"].get("setting") != "walk"
            and r["sweep_value"]["stream"] != "seeds"
        }
    )
    names = {"jsdr": "JSDR α = 0.95"}
    header = ["settings", "noise", *[names.get(a, a) for a in algs]]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for setting in walk["settings"]:
        for stream in streams:
            cells = [setting["label"], stream.replace("recorded ", "recorded stream ")]
            for a in algs:
                r = next((r for r in rows if r["group"] == f"{a} | {setting['key']} | {stream}"), None)
                if (
                    r is None
                    and setting["key"] == "jsdr_run_settings"
                    and stream == "recorded " + Path(walk["streams"][a]).stem
                ):
                    r = next((r for r in rows if r["group"] == f"{a} | as_coded | recorded"), None)
                cells.append(recorded_cell(r, "subsea") if r else "-")
            lines.append("| " + " | ".join(cells) + " |")
        if not walk["seeds"]:
            continue
        seeded_key = "as_coded" if setting["key"] == "jsdr_run_settings" else setting["key"]
        cells = [setting["label"], f"seeds 1-{len(walk['seeds'])}: median shutdown (shut down/runs)"]
        for a in algs:
            cells.append(seeded_cell([r for r in rows if r["group"] == f"{a} | {seeded_key}"], "shutdown_cycle"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def portable_path(path: str | Path, out_dir: Path) -> str:
    """A file as a stored output names it, never by this machine's absolute path: a file of the
    reference folder as ``reference:<path>`` (the scenarios' own notation, valid wherever
    ``IDOPT_REFERENCE_DIR`` points, and in a copy of the output elsewhere), any other file relative
    to the output folder."""
    file = Path(path).resolve()
    return reference_name(file, reference_dir()) or Path(os.path.relpath(file, out_dir.resolve())).as_posix()


def write_ablation(out_dir: Path, rows: list[dict], walk: dict, command: str, seconds: float | None = None) -> str:
    """ablation.md (the tables), ablation.csv (every run's metrics), walk.json; returns the Markdown."""
    out_dir.mkdir(parents=True, exist_ok=True)
    text = [f"# Ablation of the {walk['case']} case: as_coded -> paper\n", f"`{command}`\n"]
    if seconds is not None:
        text.append(f"({len(rows)} runs, {seconds:.0f} s wall-clock)\n")
    confound = confound_markdown(rows, walk)
    if confound:
        text += ["\n## The settings of the paper's runs (as_coded)\n", confound]
    text += [
        "\n## One decision point at a time\n",
        ablation_markdown(rows, walk),
        f"\nRecorded stream: one run on the original runs' noise ({STREAM_NOTE[walk['case']]}). "
        "Seeds: KM median (events/runs) of times to an event, premature = shut down while the plant's "
        "D2 weight < 0.5 (count/runs), gap = mean over seeds of the mean economic gap per "
        "operating cycle. Δ: paired difference to the previous step of the same algorithm, mean [BCa "
        "bootstrap 95 %], Wilcoxon signed-rank p (censored shutdowns rank last).\n",
    ]
    md = "".join(text)
    (out_dir / "ablation.md").write_text(md)
    streams = {a: portable_path(path, out_dir) for a, path in walk.get("streams", {}).items()}
    (out_dir / "walk.json").write_text(json.dumps({**walk, "streams": streams}, indent=1, default=str))
    metrics = sorted({k for r in rows for k in r["metrics"]})
    with (out_dir / "ablation.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["group", "algorithm", "step", "setting", "stream", "seed", *metrics])
        for r in rows:
            sv = r["sweep_value"]
            w.writerow(
                [
                    r["group"],
                    r["algorithm"],
                    sv["key"],
                    sv["setting"],
                    sv["stream"],
                    r["seed"],
                    *[csv_cell(r["metrics"], m) for m in metrics],
                ]
            )
    return md
