"""The constants of the operator console: alarm states and priorities with their words, alarm
kinds, the run life cycle (which control is allowed from which status) and the algorithms."""

from typing import Any

from fastapi import APIRouter, Request

from idopt.api.deps import Viewer
from idopt.api.schemas import ConsoleOut
from idopt.api.services.alarms import SHELVABLE, STATE_TEXT
from idopt.api.services.lifecycle import TERMINAL, TRANSITIONS, RunAction
from idopt.api.states import ATTENTION_ORDER, PRIORITY_ORDER, AlarmState, Priority, RunStatus
from idopt.controller.policies import POLICIES
from idopt.engine.alarms import KIND_TEXT
from idopt.engine.conditions import identifies_by_belief

router = APIRouter(prefix="/api", tags=["operations"])

PRIORITY_BADGE = {
    Priority.critical: ("CRIT", "diamond", "Critical"),
    Priority.high: ("HIGH", "triangle", "High"),
    Priority.medium: ("MED", "square", "Medium"),
    Priority.low: ("LOW", "circle", "Low"),
}
STATUS_TEXT = {
    RunStatus.created: "Created (not started)",
    RunStatus.running: "Running",
    RunStatus.paused: "Paused",
    RunStatus.advisory: "Advisory (external plant)",
    RunStatus.finished: "Finished",
    RunStatus.stopped: "Stopped",
    RunStatus.failed: "Failed",
}
ACTION_TEXT = {
    RunAction.start: "Start",
    RunAction.pause: "Pause",
    RunAction.resume: "Resume",
    RunAction.step: "Step one cycle",
    RunAction.stop: "Stop",
}
#: short names of the algorithms of the paper (a new policy shows its registry name)
ALGORITHM_TEXT = {"baseline": "baseline (Alg. 1)", "ecm": "ECM (expected cost)", "jsdr": "JSDR (cost vs. divergence)"}


def _alarm_actions(state: AlarmState) -> list[str]:
    out = []
    if state in (AlarmState.unacknowledged, AlarmState.rtn_unacknowledged):
        out.append("acknowledge")
    if state in SHELVABLE and state is not AlarmState.shelved:
        out.append("shelve")
    if state is AlarmState.shelved:
        out.append("unshelve")
    return out


def _run_actions(status: RunStatus) -> list[str]:
    if status is RunStatus.advisory:
        return [RunAction.stop.value]
    return [a.value for a, (allowed, _) in TRANSITIONS.items() if status in allowed]


@router.get(
    "/console",
    response_model=ConsoleOut,
    summary="Constants of the operator page (states, priorities, kinds, the run life cycle, algorithms)",
)
def console(request: Request, _: Viewer) -> dict[str, Any]:
    return {
        "priorities": [
            {
                "value": p.value,
                "text": PRIORITY_BADGE[p][2],
                "label": PRIORITY_BADGE[p][0],
                "shape": PRIORITY_BADGE[p][1],
                "rank": PRIORITY_ORDER[p],
            }
            for p in Priority
        ],
        "alarm_states": [
            {
                "value": s.value,
                "text": STATE_TEXT[s],
                "rank": ATTENTION_ORDER[s],
                "needs_ack": s in (AlarmState.unacknowledged, AlarmState.rtn_unacknowledged),
                "actions": _alarm_actions(s),
            }
            for s in AlarmState
        ],
        "alarm_kinds": [{"value": k.value, "text": t} for k, t in KIND_TEXT.items()],
        "alarm_actions": [
            {"value": v, "text": t}
            for v, t in (
                ("activate", "raised"),
                ("reactivate", "raised again"),
                ("update", "changed"),
                ("escalate", "priority raised"),
                ("return_to_normal", "returned to normal"),
                ("acknowledge", "acknowledged"),
                ("shelve", "shelved"),
                ("unshelve", "unshelved"),
            )
        ],
        "run_statuses": [
            {"value": s.value, "text": STATUS_TEXT[s], "actions": _run_actions(s), "ended": s in TERMINAL}
            for s in RunStatus
        ],
        "run_actions": [{"value": a.value, "text": ACTION_TEXT[a]} for a in RunAction],
        "algorithms": [
            {
                "value": name,
                "text": ALGORITHM_TEXT.get(name, name),
                "description": spec.description,
                "uses_belief": identifies_by_belief(name),
            }
            for name, spec in POLICIES.items()
        ],
        "default_pace": request.app.state.settings.default_pace,
    }
