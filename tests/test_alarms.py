"""Alarm management in the engine (engine/alarms.py): one alarm per condition and run, on- and
off-delays, chattering, and the measured flood of the as-coded subsea baseline run."""

from __future__ import annotations

from collections import Counter

import pytest

from idopt import Run, load_scenario
from idopt.engine.alarms import AlarmKind, AlarmRules, AlarmTracker, Condition, Delays, Priority


def degraded(model: str, priority: Priority = Priority.medium) -> Condition:
    return Condition(AlarmKind.degraded_state, priority, f"{model} identified", {"model": model}, source=model)


def run_tracker(tracker: AlarmTracker, pattern: list[list[Condition]]) -> list[tuple[int, str, str]]:
    out = []
    for cycle, conditions in enumerate(pattern, start=1):
        out += [(cycle, e["event"], e["source"]) for e in tracker.evaluate(cycle, conditions)]
    return out


def test_on_delay_and_off_delay():
    tracker = AlarmTracker(AlarmRules(delays={"degraded_state": Delays(on=3, off=2)}))
    d1 = [degraded("D1")]
    # held 2 cycles: no alarm; held 3: raised at the third; absent 1: still active; absent 2: cleared
    events = run_tracker(tracker, [d1, d1, [], d1, d1, d1, [], d1, [], []])
    assert events == [(6, "raised", "D1"), (10, "cleared", "D1")]


def test_a_state_change_updates_the_alarm_and_a_return_reuses_its_id():
    tracker = AlarmTracker()
    first = tracker.evaluate(1, [degraded("D1")])
    update = tracker.evaluate(2, [degraded("D2", Priority.high)])
    assert [e["event"] for e in first] == ["raised"] and [e["event"] for e in update] == ["updated"]
    assert update[0]["id"] == first[0]["id"] and update[0]["priority"] == "high"
    assert tracker.evaluate(3, [degraded("D2", Priority.high)]) == []  # nothing changed: no event
    cleared = tracker.evaluate(4, [])
    again = tracker.evaluate(5, [degraded("D1")])
    assert cleared[0]["event"] == "cleared" and again[0]["event"] == "raised"
    assert again[0]["id"] == first[0]["id"]  # one alarm per condition and run


def test_chattering_alarm_is_latched():
    rules = AlarmRules(chatter_activations=3, chatter_window=20, chatter_off_delay=10)
    tracker = AlarmTracker(rules)
    d1 = [degraded("D1")]
    events = run_tracker(tracker, [d1, [], d1, [], d1, [], [], [], [], [], [], [], [], [], [], []])
    # Two activations clear at once; the third within the window is chattering: it holds 10 cycles.
    assert events == [
        (1, "raised", "D1"),
        (2, "cleared", "D1"),
        (3, "raised", "D1"),
        (4, "cleared", "D1"),
        (5, "raised", "D1"),
        (15, "cleared", "D1"),
    ]


def test_state_round_trip_keeps_the_delays():
    rules = AlarmRules(delays={"degraded_state": Delays(on=3, off=1)})
    tracker = AlarmTracker(rules)
    tracker.evaluate(1, [degraded("D1")])
    tracker.evaluate(2, [degraded("D1")])
    again = AlarmTracker(rules)
    again.restore(tracker.state())
    assert [e["event"] for e in again.evaluate(3, [degraded("D1")])] == ["raised"]
    old = AlarmTracker(rules)  # a state stored before delays existed
    old.restore({"active": [], "next_id": 4})
    assert old.next_id == 4 and old.evaluate(1, [degraded("D1")]) == []


@pytest.mark.reference
def test_the_as_coded_subsea_baseline_raises_a_handful_of_alarms(reference):
    """Issue 17: this run raised 28 alarms (21 of them 'D1 identified', some at belief 0.04)
    before alarm management; now one per condition, and none for a one-cycle identification."""
    result = Run(load_scenario("subsea_as_coded"), algorithm="baseline").run()
    raised = [a for c in result.cycles for a in c.alarms if a.event == "raised"]
    assert len(raised) <= 5, Counter((a.kind, a.source) for a in raised)
    kinds = Counter(a.kind for a in raised)
    assert kinds["degraded_state"] == 1 and kinds["shutdown"] == 1
    updates = [a for c in result.cycles for a in c.alarms if a.event == "updated"]
    assert [(a.source, a.priority) for a in updates] == [("D2", "high")]  # D1 -> D2 updates the one alarm
    assert all("belief" not in a.message for a in raised + updates)  # the baseline does not use its belief
    assert "least total modifier" in raised[0].message if raised[0].kind == "degraded_state" else True
