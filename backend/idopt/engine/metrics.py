"""Summary of a run: identification per phase of the true plant state, economics, failures."""

from __future__ import annotations

from collections import Counter

import numpy as np

from idopt.cases import CaseStudy


def phases(records: list[dict]) -> list[dict]:
    """Maximal runs of operating cycles with the same true state (a model name or a blend 'A->B')."""
    out: list[dict] = []
    for rec in records:
        label = rec.get("true_state")
        if rec.get("plant_state") != "running" or label is None:
            continue
        if out and out[-1]["state"] == label and out[-1]["end"] == rec["cycle"] - 1:
            out[-1]["end"] = rec["cycle"]
            out[-1]["identified"].append(rec.get("identified"))
        else:
            out.append({"state": label, "start": rec["cycle"], "end": rec["cycle"],
                        "identified": [rec.get("identified")]})
    return out


def held_from(identified: list, target: str, start: int) -> int | None:
    """First cycle from which ``target`` is identified at every cycle to the end of the list."""
    if not identified or identified[-1] != target:
        return None
    i = len(identified) - 1
    while i > 0 and identified[i - 1] == target:
        i -= 1
    return start + i


def first_cycle(identified: list, target: str, start: int) -> int | None:
    return next((start + i for i, m in enumerate(identified) if m == target), None)


def summarize(case: CaseStudy, records: list[dict], models: list[str]) -> dict:
    """JSON-ready summary; economic figures need a simulated plant (``economic_gap``)."""
    table = []
    for ph in phases(records):
        ids = ph.pop("identified")
        counts = Counter(m for m in ids if m is not None)
        state = ph["state"]
        ph.update({
            "cycles": len(ids),
            "most_identified": counts.most_common(1)[0][0] if counts else None,
            "identified_counts": dict(counts),
            "fraction_correct": (sum(m == state for m in ids) / len(ids)) if state in models else None,
            "first_correct_cycle": first_cycle(ids, state, ph["start"]) if state in models else None,
            "held_from_cycle": held_from(ids, state, ph["start"]) if state in models else None,
        })
        table.append(ph)
    running = [r for r in records if r.get("plant_state") == "running"]
    gaps = [r["economic_gap"] for r in running if r.get("economic_gap") is not None]
    production = [r["production"] for r in records if r.get("production") is not None]
    failures = sum(1 for r in running if r.get("solver", {}).get("status") != "ok")
    raised = Counter(a["kind"] for r in records for a in r.get("alarms", []) if a["event"] == "raised")
    return {
        "phases": table,
        "cycles": len(records),
        "operating_cycles": len(running),
        "mean_economic_gap": float(np.mean(gaps)) if gaps else None,
        "total_economic_gap": float(np.sum(gaps)) if gaps else None,
        "objective_unit": case.objective_unit,
        "total_production": float(np.sum(production)) if production else None,
        "production_unit": case.production_unit,
        "solver_failures": failures,
        "alarms_raised": dict(raised),
    }
