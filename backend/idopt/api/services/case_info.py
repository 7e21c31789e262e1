"""The facts of a run's case study that the page needs: variables with units, models,
constraints, the plant's schedule, the case's rules."""

from __future__ import annotations

from typing import Any

from idopt.api import schemas
from idopt.cases import get_case_class
from idopt.scenario import Scenario


def case_info(sc: Scenario, horizon: int, advisory: bool) -> dict[str, Any]:
    """JSON-ready :class:`schemas.CaseInfo`; the schedule (the simulated plant's true state per
    cycle) is empty for an advisory run, whose plant is outside."""
    case = get_case_class(sc.case).from_parameters(sc.plant)

    def var(v: Any) -> dict[str, Any]:
        return {"name": v.name, "unit": v.unit, "lower": v.lower, "upper": v.upper, "description": v.description}

    names = [d.name for d in case.disturbances]
    schedule = (
        []
        if advisory
        else [
            {
                "cycle": k,
                "state": case.plant_label(k),
                "health": case.plant_health(k),
                "disturbance": dict(zip(names, case.disturbance_at(k).tolist(), strict=True)),
            }
            for k in range(1, horizon + 1)
        ]
    )
    return schemas.CaseInfo.model_validate(
        {
            "case": sc.case,
            "method": sc.method.value,
            "inputs": [var(v) for v in case.inputs],
            "outputs": [var(v) for v in case.outputs],
            "disturbances": [var(v) for v in case.disturbances],
            "models": list(case.model_names),
            "constraints": [
                {"name": c.name, "unit": c.unit, "lower": c.lower, "upper": c.upper} for c in case.constraints()
            ],
            "objective_unit": case.objective_unit,
            "production_unit": case.production_unit,
            "degraded": case.model_alarm_priority(),
            "schedule": schedule,
            "shutdown": sc.shutdown.model_dump() if sc.shutdown else None,
            "maintenance": sc.maintenance.model_dump(),
        }
    ).model_dump(mode="json")
