"""The trade-off studies of docs/exploration.md: for each case, ECM, the baseline, the paper's alpha
rule, the value-of-information rule (horizons 20 and 200) and fixed alphas, the same seeds for
every group (issue 12). Each case's study folder gets report.html (the Pareto chart, the paired
differences from ECM, the saturation per cycle), paired.md, pareto.csv, summary.md.

    python docs/scripts/tradeoff.py --seeds 1-10                    # what docs/exploration.md reports
    python docs/scripts/tradeoff.py --seeds 1 --set cycles=4 --out /tmp/t   # a smoke run (CI)

Runs are stored per seed and reused, so more seeds can be added to a finished study; ``--rescore``
rewrites the outputs from the stored runs without running any (after a change to the tables).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from idopt.cli import main as idopt

#: the fixed alphas of each case's curve (the subsea case's runs are 4x longer: a coarser curve)
ALPHAS = {"cstr": "0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,0.95", "subsea": "0,0.25,0.5,0.75,0.95"}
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-10")
    p.add_argument("--cases", default="cstr,subsea")
    p.add_argument("--alphas", help="the fixed alphas of the curve, comma-separated (default: ALPHAS)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="passed to idopt study")
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "studies")
    p.add_argument("--rescore", action="store_true", help="run nothing: the outputs from the stored runs")
    args = p.parse_args(argv)
    # the reports record the command: a path relative to where it ran, not this machine's absolute one
    out = Path(os.path.relpath(args.out.resolve(), Path.cwd()))
    for case in args.cases.split(","):
        scenario, metrics = CASES[case]
        extra = [a for s in args.set for a in ("--set", s)]
        code = idopt(
            [
                "study",
                scenario,
                "--algorithms",
                "baseline,ecm,jsdr",
                "--seeds",
                args.seeds,
                "--workers",
                "1",
                *extra,
                "--sweep",
                f"jsdr.alpha={args.alphas or ALPHAS[case]},{RULES}",
                "--out",
                str(out / f"{case}_tradeoff"),
                "--metrics",
                metrics,
                *(["--rescore"] if args.rescore else []),
            ]
        )
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main())
