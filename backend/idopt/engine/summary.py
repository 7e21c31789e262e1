"""Summary of a run: identification per phase of the true plant state, economics, failures."""

from __future__ import annotations

from collections import Counter

import numpy as np

from idopt.cases import CaseStudy
from idopt.engine.record import CycleRecord, PhaseSummary, RunSummary


def phases(records: list[CycleRecord]) -> list[tuple[str, int, int, list[str | None]]]:
    """Maximal runs of operating cycles with one true state (a model name or a blend 'A->B'):
    (state, first cycle, last cycle, the identified model of each cycle)."""
    out: list[tuple[str, int, int, list[str | None]]] = []
    for rec in records:
        label = rec.true_state
        if not rec.running or label is None:
            continue
        if out and out[-1][0] == label and out[-1][2] == rec.cycle - 1:
            state, start, _, ids = out[-1]
            out[-1] = (state, start, rec.cycle, [*ids, rec.identified])
        else:
            out.append((label, rec.cycle, rec.cycle, [rec.identified]))
    return out


def held_from(identified: list[str | None], target: str, start: int) -> int | None:
    """First cycle from which ``target`` is identified at every cycle to the end of the list."""
    if not identified or identified[-1] != target:
        return None
    i = len(identified) - 1
    while i > 0 and identified[i - 1] == target:
        i -= 1
    return start + i


def first_cycle(identified: list[str | None], target: str, start: int) -> int | None:
    return next((start + i for i, m in enumerate(identified) if m == target), None)


def summarize(case: CaseStudy, records: list[CycleRecord], models: list[str]) -> RunSummary:
    """The run's summary; economic figures need a simulated plant (``economic_gap``)."""
    table = []
    for state, start, end, ids in phases(records):
        counts = Counter(m for m in ids if m is not None)
        pure = state in models
        table.append(
            PhaseSummary(
                state=state,
                start=start,
                end=end,
                cycles=len(ids),
                most_identified=counts.most_common(1)[0][0] if counts else None,
                identified_counts=dict(counts),
                fraction_correct=(sum(m == state for m in ids) / len(ids)) if pure else None,
                first_correct_cycle=first_cycle(ids, state, start) if pure else None,
                held_from_cycle=held_from(ids, state, start) if pure else None,
            )
        )
    running = [r for r in records if r.running]
    gaps = [r.economic_gap for r in running if r.economic_gap is not None]
    production = [r.production for r in records if r.production is not None]
    failures = sum(1 for r in running if r.solver.status != "ok")
    raised = Counter(a.kind for r in records for a in r.alarms if a.event == "raised")
    return RunSummary(
        phases=table,
        cycles=len(records),
        operating_cycles=len(running),
        mean_economic_gap=float(np.mean(gaps)) if gaps else None,
        total_economic_gap=float(np.sum(gaps)) if gaps else None,
        objective_unit=case.objective_unit,
        total_production=float(np.sum(production)) if production else None,
        production_unit=case.production_unit,
        solver_failures=failures,
        alarms_raised=dict(raised),
    )
