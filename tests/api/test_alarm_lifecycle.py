"""ISA-18.2 alarm life cycle (api/services/alarms.py) on an in-memory database."""

from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import select

from idopt.api.db import AuditRow, Database, RunRow
from idopt.api.services import alarms as rules


@pytest.fixture
def session():
    db = Database("sqlite://")
    with db.sessions() as s:
        s.add(RunRow(id=1, scenario="t", scenario_data={}, base_dir=".", algorithm="ecm", seed=0, horizon=10))
        s.flush()
        yield s


def raise_(s, engine_id=1, kind="degraded_state", running=True):
    ev = {
        "event": "raised",
        "id": engine_id,
        "cycle": 3,
        "kind": kind,
        "source": "D1",
        "priority": "medium",
        "message": "D1 identified",
        "values": {"belief": 0.9},
    }
    ((alarm, _entry),) = rules.apply_engine_events(s, 1, [ev], plant_running=running)
    return alarm


def clear(s, engine_id=1):
    return rules.apply_engine_events(s, 1, [{"event": "cleared", "id": engine_id, "cycle": 7}], True)


def test_activate_acknowledge_return_to_normal(session):
    a = raise_(session)
    assert (a.state, a.active) == ("unacknowledged", True)
    entry = rules.acknowledge(session, a, "op", "operator", "seen")
    assert a.state == "acknowledged" and entry.from_state == "unacknowledged" and a.acked_by == "op"
    assert rules.acknowledge(session, a, "op", "operator", "again") is None  # idempotent: no new entry
    clear(session)
    assert (a.state, a.active, a.cleared_cycle) == ("normal", False, 7)


def test_return_to_normal_unacknowledged_then_acknowledged(session):
    a = raise_(session)
    clear(session)
    assert a.state == "rtn_unacknowledged"
    rules.acknowledge(session, a, "op", "operator", "late")
    assert a.state == "normal"
    assert rules.acknowledge(session, a, "op", "operator", "late again") is None


def test_shelve_hides_and_unshelve_annunciates_again(session):
    a = raise_(session)
    rules.shelve(session, a, "op", "operator", "known", datetime.now(UTC) + timedelta(hours=1))
    assert a.state == "shelved"
    with pytest.raises(rules.IllegalTransition):
        rules.acknowledge(session, a, "op", "operator", "no")
    rules.unshelve(session, a, "op", "operator", None)
    assert a.state == "unacknowledged"  # still active: it annunciates again
    with pytest.raises(rules.IllegalTransition):
        rules.unshelve(session, a, "op", "operator", None)


def test_shelve_expiry(session):
    a = raise_(session)
    rules.shelve(session, a, "op", "operator", "brief", datetime.now(UTC) + timedelta(hours=1))
    clear(session)
    assert a.state == "shelved" and not a.active
    a.shelved_until = datetime.now(UTC) - timedelta(seconds=1)
    ((expired, entry),) = rules.expire_shelves(session)
    assert expired is a and a.state == "normal" and entry.actor == "system"


def test_suppressed_while_the_plant_is_shut_down(session):
    a = raise_(session, kind="constraint_violation", running=False)
    assert a.state == "suppressed"
    with pytest.raises(rules.IllegalTransition):
        rules.acknowledge(session, a, "op", "operator", "no")
    with pytest.raises(rules.IllegalTransition):
        rules.shelve(session, a, "op", "operator", "no", datetime.now(UTC) + timedelta(hours=1))
    shutdown = raise_(session, engine_id=2, kind="shutdown", running=False)
    assert shutdown.state == "unacknowledged"  # the shutdown itself is never suppressed
    clear(session)
    assert a.state == "normal"


def test_shelving_needs_a_future_expiry(session):
    a = raise_(session)
    with pytest.raises(ValueError, match="future"):
        rules.shelve(session, a, "op", "operator", "x", datetime.now(UTC) - timedelta(minutes=1))


def test_audit_trail_is_append_only(session):
    a = raise_(session)
    rules.acknowledge(session, a, "op", "operator", "seen")
    session.flush()
    trail = list(session.scalars(select(AuditRow).order_by(AuditRow.id)))
    assert [(e.action, e.from_state, e.to_state) for e in trail] == [
        ("activate", None, "unacknowledged"),
        ("acknowledge", "unacknowledged", "acknowledged"),
    ]
    trail[0].comment = "rewritten"
    with pytest.raises(RuntimeError, match="append-only"):
        session.flush()
    session.rollback()


def test_a_condition_that_returns_reactivates_its_alarm(session):
    a = raise_(session)
    rules.acknowledge(session, a, "op", "operator", None)  # the comment is optional
    clear(session)
    assert a.state == "normal"
    again = raise_(session)  # the same engine id: the same alarm, not a new one
    assert again is a and (a.state, a.active, a.acked_by) == ("unacknowledged", True, None)
    assert a.values["activations"] == 2
    actions = [e.action for e in session.scalars(select(AuditRow).order_by(AuditRow.id))]
    assert actions == ["activate", "acknowledge", "return_to_normal", "reactivate"]


def test_a_higher_priority_annunciates_again(session):
    a = raise_(session)
    rules.acknowledge(session, a, "op", "operator", "seen")
    update = {
        "event": "updated",
        "id": 1,
        "cycle": 9,
        "kind": "degraded_state",
        "source": "D2",
        "priority": "high",
        "message": "D2 identified",
        "values": {},
    }
    ((changed, entry),) = rules.apply_engine_events(session, 1, [update], True)
    assert changed is a and (a.source, a.priority, a.state) == ("D2", "high", "unacknowledged")
    assert entry.action == "escalate"


def test_alarms_of_an_ended_run_return_to_normal(tmp_path):
    db = Database(f"sqlite:///{tmp_path / 'a.db'}")

    class Sink:
        def __init__(self):
            self.published = []

        def publish(self, topic, msg):
            self.published.append((topic, msg))

    with db.sessions.begin() as s:
        s.add(
            RunRow(
                id=1,
                scenario="t",
                scenario_data={},
                base_dir=".",
                algorithm="ecm",
                seed=0,
                horizon=10,
                status="finished",
                cycles=10,
            )
        )
        s.flush()
        a = raise_(s)
        b = raise_(s, engine_id=2, kind="shutdown")
        rules.acknowledge(s, b, "op", "operator", "seen")
    sink = Sink()
    assert rules.close_ended_runs(db, sink, run_id=1) == 2  # the run just ended: on its stream too
    with db.sessions() as s:
        a, b = s.get(rules.AlarmRow, a.id), s.get(rules.AlarmRow, b.id)
        assert (a.state, a.active, b.state, b.active) == ("rtn_unacknowledged", False, "normal", False)
    assert {t for t, _ in sink.published} == {"run:1", "alarms"}
    assert rules.close_ended_runs(db, sink) == 0
    db.dispose()
