"""The life cycle of a run: the control actions and the statuses each is allowed from.

::

    created, paused            --start-->  running
    paused                     --resume--> running
    running                    --pause-->  paused
    created, paused            --step-->   paused (after one more cycle)
    created, running, paused,
    advisory                   --stop-->   stopped
    running  --its worker--> finished | failed;  advisory --its last observation--> finished
"""

from __future__ import annotations

from enum import StrEnum

from idopt.api.states import RunStatus
from idopt.errors import Conflict


class RunAction(StrEnum):
    start = "start"
    pause = "pause"
    resume = "resume"
    step = "step"  # one cycle, then paused
    stop = "stop"


TERMINAL = frozenset({RunStatus.finished, RunStatus.stopped, RunStatus.failed})
#: the statuses each action is allowed from, and the status it moves the run to
TRANSITIONS: dict[RunAction, tuple[frozenset[RunStatus], RunStatus]] = {
    RunAction.start: (frozenset({RunStatus.created, RunStatus.paused}), RunStatus.running),
    RunAction.resume: (frozenset({RunStatus.paused}), RunStatus.running),
    RunAction.pause: (frozenset({RunStatus.running}), RunStatus.paused),
    RunAction.step: (frozenset({RunStatus.created, RunStatus.paused}), RunStatus.paused),
    RunAction.stop: (
        frozenset({RunStatus.created, RunStatus.running, RunStatus.paused, RunStatus.advisory}),
        RunStatus.stopped,
    ),
}


def next_status(run_id: int, status: RunStatus, action: RunAction, advisory: bool) -> RunStatus:
    """The status ``action`` moves a run to; :class:`Conflict` when its status does not allow it."""
    if advisory and action is not RunAction.stop:
        raise Conflict(f"run {run_id} is advisory: POST its observations; only 'stop' applies")
    allowed, target = TRANSITIONS[action]
    if status not in allowed:
        raise Conflict(f"cannot {action} run {run_id}: it is {status}")
    return target


__all__ = ["TERMINAL", "TRANSITIONS", "RunAction", "RunStatus", "next_status"]
