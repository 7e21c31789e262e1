"""The states of runs and alarms. Their values are the strings stored in the database and sent
over the API, so databases written before these enums read back unchanged."""

from __future__ import annotations

from enum import StrEnum

from idopt.engine.alarms import Priority


class RunStatus(StrEnum):
    """Where a run is in its life cycle (the transitions: :mod:`idopt.api.services.lifecycle`)."""

    created = "created"
    running = "running"
    paused = "paused"
    advisory = "advisory"  # an external plant POSTs its observations
    finished = "finished"
    stopped = "stopped"
    failed = "failed"


class AlarmState(StrEnum):
    """ISA-18.2 / IEC 62682 alarm states (the transitions: :mod:`idopt.api.services.alarms`)."""

    unacknowledged = "unacknowledged"  # active, not acknowledged
    acknowledged = "acknowledged"  # active
    rtn_unacknowledged = "rtn_unacknowledged"  # returned to normal, not acknowledged
    shelved = "shelved"  # hidden by an operator until an expiry
    suppressed = "suppressed"  # by design: raised while the plant is shut down
    normal = "normal"  # closed


class ApprovalStatus(StrEnum):
    """A recommended setpoint change of a supervised run (the transitions: :mod:`idopt.api.services.approvals`)."""

    pending = "pending"  # waiting for an operator
    approved = "approved"  # approved, not yet written
    written = "written"  # written to the plant
    failed = "failed"  # approved, but the plant refused the write or could not be reached
    rejected = "rejected"  # an operator said no: the setpoints are held
    expired = "expired"  # the plant reached its next steady state (or the run ended) first


#: the order an operator works alarms in: unacknowledged first, closed last
ATTENTION_ORDER = {
    AlarmState.unacknowledged: 0,
    AlarmState.rtn_unacknowledged: 1,
    AlarmState.acknowledged: 2,
    AlarmState.shelved: 3,
    AlarmState.suppressed: 4,
    AlarmState.normal: 5,
}
#: the most urgent first
PRIORITY_ORDER = {Priority.critical: 0, Priority.high: 1, Priority.medium: 2, Priority.low: 3}

__all__ = ["ATTENTION_ORDER", "PRIORITY_ORDER", "AlarmState", "ApprovalStatus", "Priority", "RunStatus"]
