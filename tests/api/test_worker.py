"""When a run's next cycle is due (services/worker.Commands): the pace is a rate. Clock values are
given, never read, so nothing here depends on how fast the machine is."""

from __future__ import annotations

from idopt.api.services.worker import Commands


def running(pace: float | None) -> Commands:
    commands = Commands(pace)
    commands.running = True
    return commands


def test_cycles_begin_one_period_apart_whatever_a_cycle_takes():
    commands = running(pace=8.0)
    commands.stepped(started=100.0)  # the cycle took, say, 30 ms: it ended at 100.03
    assert commands.due == 100.125
    assert not commands.ready(100.124) and commands.ready(100.125)
    assert abs(commands.wait(100.03) - 0.095) < 1e-12  # 1/8 s after the start, not after the end


def test_a_cycle_slower_than_the_pace_is_followed_at_once_and_without_a_burst():
    commands = running(pace=8.0)
    commands.stepped(started=100.0)
    assert commands.ready(100.5) and commands.wait(100.5) == 0.0  # took 0.5 s: the next one now
    commands.stepped(started=100.5)
    assert not commands.ready(100.6)  # the lost time is not made up by stepping faster


def test_after_a_long_pause_the_first_cycle_is_due_and_the_next_one_period_later():
    commands = running(pace=2.0)
    commands.stepped(started=10.0)
    commands.running = False
    assert not commands.ready(500.0) and commands.wait(500.0) is None  # paused: nothing due
    commands.running = True
    assert commands.ready(500.0)
    commands.stepped(started=500.0)
    assert not commands.ready(500.4) and commands.ready(500.5)


def test_without_a_pace_every_cycle_is_due_and_single_steps_are_used_up():
    fast = running(pace=None)
    fast.stepped(started=1.0)
    assert fast.ready(1.0) and fast.wait(1.0) == 0.0
    paused = Commands(pace=1.0)
    paused.steps = 2
    assert paused.ready(0.0)
    paused.stepped(started=0.0)
    paused.stepped(started=0.1)
    assert paused.steps == 0 and not paused.ready(5.0)
