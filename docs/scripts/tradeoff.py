"""The trade-off studies of docs/exploration.md: for each case, ECM, the baseline, the paper's alpha
rule, the value-of-information rule (horizons 20 and 200) and fixed alphas, the same seeds for
every group (issue 12), at the scenario's noise (``<case>_tradeoff``) and at the noise levels of
``NOISE`` (``<case>_tradeoff_sigma<value>``, a coarser curve), where the models' predictions
overlap more or less. Each study folder gets report.html (the Pareto chart, the paired
differences from ECM, the saturation per cycle), paired.md, pareto.csv, summary.md; then
``<out>/exploring.md`` sums every study up in one table each (each group minus ECM, paired per
seed; the section "When does exploring pay?" of docs/results.md is that file).

    python docs/scripts/tradeoff.py --seeds 1-10 --workers 2        # what docs/exploration.md reports
    python docs/scripts/tradeoff.py --seeds 1 --set cycles=4 --out /tmp/t   # a smoke run (CI)

Runs are stored per seed and reused, so more seeds can be added to a finished study; ``--rescore``
rewrites the outputs from the stored runs without running any (after a change to the tables).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path

import plotly.offline

from idopt.cli import main as idopt
from idopt.study.statistics import fmt_interval

#: the fixed alphas of each case's curve (the subsea case's runs are 4x longer, and every alpha from 0.25
#: on applies ECM's input there: its curve is 0.05 apart only up to 0.25)
ALPHAS = {
    "cstr": ",".join(f"{a / 100:g}" for a in range(0, 100, 5)),
    "subsea": "0,0.05,0.1,0.15,0.2,0.25,0.5,0.75,0.95",
}
#: the curve at the other noise levels
ALPHAS_AT_NOISE = {"cstr": "0,0.1,0.2,0.5,0.8,0.95", "subsea": "0,0.25,0.5,0.75,0.95"}
#: noise.sigma besides the scenario's own (CSTR 0.02 mol/L absolute, subsea 0.005 relative): the CSTR's
#: neighbouring models are about 1 nat apart at 0.005 and 0.01 nats at 0.05; the subsea's, saturated at
#: its own, 0.17 nats at 0.05 and 0.014 at 0.2 (docs/exploration.md)
NOISE = {"cstr": "0.005,0.05", "subsea": "0.05,0.2"}
RULES = (
    "{rule: min_value, values: [0.05, 0.95]},{rule: value_of_information},{rule: value_of_information, horizon: 200}"
)
CASES = {
    "cstr": ("cstr_paper", "mean_economic_gap,fraction_correct,time_to_identify_M13,exploration_cycles"),
    "subsea": (
        "subsea_paper",
        "mean_economic_gap,fraction_correct,time_to_identify_D1,time_to_identify_D2,"
        "premature_shutdown,exploration_cycles,saturation",
    ),
}
#: each case's own noise and the unit of its economic gap, for the summary's headings
TITLES = {
    "cstr": ("CSTR", "0.02 mol/L, absolute", "mol/L"),
    "subsea": ("Subsea compression", "0.005, relative", "(m³/s) per 10 W"),
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-10")
    p.add_argument("--cases", default="cstr,subsea")
    p.add_argument(
        "--alphas", help="the fixed alphas of every curve, comma-separated (default: ALPHAS, ALPHAS_AT_NOISE)"
    )
    p.add_argument(
        "--noise", help="noise.sigma values besides the scenario's, comma-separated; '' for none (default: NOISE)"
    )
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="passed to idopt study")
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "studies")
    p.add_argument("--rescore", action="store_true", help="run nothing: the outputs from the stored runs")
    args = p.parse_args(argv)
    # the reports record the command: a path relative to where it ran, not this machine's absolute one
    out = Path(os.path.relpath(args.out.resolve(), Path.cwd()))
    out.mkdir(parents=True, exist_ok=True)
    (out / "plotly.min.js").write_text(plotly.offline.get_plotlyjs())
    for case in args.cases.split(","):
        scenario, metrics = CASES[case]
        noise = NOISE[case] if args.noise is None else args.noise
        studies = [("", [], args.alphas or ALPHAS[case])] + [
            (f"_sigma{sigma}", ["--set", f"noise.sigma={sigma}"], args.alphas or ALPHAS_AT_NOISE[case])
            for sigma in filter(None, noise.split(","))
        ]
        for suffix, noise_set, alphas in studies:
            code = idopt(
                [
                    "study",
                    scenario,
                    "--algorithms",
                    "baseline,ecm,jsdr",
                    "--seeds",
                    args.seeds,
                    "--workers",
                    str(args.workers),
                    *[a for s in args.set for a in ("--set", s)],
                    *noise_set,
                    "--sweep",
                    f"jsdr.alpha={alphas},{RULES}",
                    "--out",
                    str(out / f"{case}_tradeoff{suffix}"),
                    "--metrics",
                    metrics,
                    "--plotly-js",  # one copy for every study: docs/studies/plotly.min.js
                    "../plotly.min.js",
                    *(["--rescore"] if args.rescore else []),
                ]
            )
            if code:
                return code
    section = write_summary(
        args.out, [c for c in CASES if c in args.cases.split(",")], command=sys.argv[1:] if argv is None else argv
    )
    print(f"summary of the studies: {section}")
    return 0


def _holm(p_values: list[float]) -> list[float]:
    """Holm's step-down adjustment of ``p_values`` (one family: a study's groups against ECM)."""
    order = sorted(range(len(p_values)), key=p_values.__getitem__)
    adjusted, running = [1.0] * len(p_values), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[i]))
        adjusted[i] = running
    return adjusted


def _difference(row: dict, p_holm: float, relative: bool = False) -> str:
    """``mean [BCa low, high], p = .. (Holm ..)`` (``relative``: also the mean as a % of ECM's), in
    bold where the interval excludes 0 and the Holm-adjusted Wilcoxon p is below 0.05: a
    difference beyond the seed-to-seed noise, however small."""
    mean, low, high, ecm = (float(row[k]) for k in ("mean_diff", "boot_low", "boot_high", "mean_a"))
    if int(row["ties"]) == int(row["n"]):
        return f"0 (equal at all {row['n']} seeds)"
    counts = f"{row['b_higher']} / {row['b_lower']} / {row['ties']}"
    pct = 100 * mean / ecm if relative and ecm else None
    share = "" if pct is None else f" = {pct:+.0f} %" if abs(pct) >= 100 else f" = {pct:+.2g} %"
    p = float(row["p_wilcoxon"])
    text = f"{mean:+.3g}{share} {fmt_interval(low, high)}, p = {p:.3g} (Holm {p_holm:.2g}; {counts})"
    return f"**{text}**" if (low > 0 or high < 0) and p_holm < 0.05 else text


def write_summary(out: Path, cases: list[str], command: list[str] | None) -> Path:
    """``out/exploring.md``: per study found under ``out``, one row per group: group − ECM in the
    economic gap and the fraction of correct identifications (mean over seeds [95 % BCa interval],
    Wilcoxon signed-rank p, Holm-adjusted over the study's groups, seeds higher / lower / equal),
    the cycles it explored and the saturation JS/H(ρ) at its applied inputs."""
    lines = [
        "_Written by `python docs/scripts/tradeoff.py" + "".join(f" {a}" for a in (command or [])) + "` from the "
        "studies' `paired.csv` and `summary.json` (docs/studies/). Each row is a group minus ECM, paired per seed "
        "(the same noise for every group at a seed): mean (for the gap also as a % of ECM's) [95 % BCa bootstrap "
        "interval], Wilcoxon signed-rank p "
        "and, in brackets, the p adjusted by Holm over the study's groups and the seeds higher / lower / equal. "
        "**Bold**: the interval excludes 0 and the adjusted p is below 0.05, a difference beyond the seed-to-seed "
        "noise. Lower economic gap is better, higher fraction correct is better. The discussion is in "
        "[exploration.md](exploration.md)._\n\n",
    ]
    for case in cases:
        name, own_noise, unit = TITLES[case]
        for folder in sorted(out.glob(f"{case}_tradeoff*"), key=lambda f: (f.name != f"{case}_tradeoff", f.name)):
            if not (folder / "paired.csv").is_file():
                continue
            sigma = (
                folder.name.removeprefix(f"{case}_tradeoff").removeprefix("_sigma") or f"{own_noise} (the scenario's)"
            )
            with (folder / "paired.csv").open() as fh:
                rows = [r for r in csv.DictReader(fh) if r["metric"] in ("mean_economic_gap", "fraction_correct")]
            groups = json.loads((folder / "summary.json").read_text())["groups"]
            seeds = groups["ecm"]["mean_economic_gap"]["n"]
            lines += [
                f"### {name}, noise σ = {sigma}, {seeds} seeds (`docs/studies/{folder.name}/`)\n\n",
                f"| group − ECM | Δ economic gap per cycle ({unit}) | Δ fraction correct | explores (cycles) "
                "| JS/H(ρ) |\n",
                "|---|---|---|---|---|\n",
            ]
            holm = {}
            for metric in ("mean_economic_gap", "fraction_correct"):
                of_metric = [r for r in rows if r["metric"] == metric]
                for r, p_holm in zip(of_metric, _holm([float(r["p_wilcoxon"]) for r in of_metric]), strict=True):
                    holm[r["group"], metric] = (r, p_holm)
            labels = {r["group"]: r["label"] for r in rows}  # in the rows' order
            for group, label in labels.items():
                stats = groups[group]
                explores = stats.get("exploration_cycles", {}).get("mean")
                saturation = stats.get("saturation", {}).get("mean")
                lines.append(
                    f"| {label} | {_difference(*holm[group, 'mean_economic_gap'], relative=True)} "
                    f"| {_difference(*holm[group, 'fraction_correct'])} "
                    f"| {'-' if explores is None else f'{explores:.3g}'} "
                    f"| {'-' if saturation is None else f'{saturation:.6g}'} |\n"
                )
            lines.append("\n")
    path = out / "exploring.md"
    path.write_text("".join(lines))
    return path


if __name__ == "__main__":
    sys.exit(main())
