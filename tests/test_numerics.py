"""The numerics profiles (model/numerics.py): the fast profile follows the reference
implementation's trajectories, compiled functions give bitwise the interpreter's numbers, a
library is compiled once per problem and machine, and without a compiler nothing breaks."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from idopt import Run, load_scenario, parse_scenario
from idopt.engine.output import dumps
from idopt.model import compiled, numerics, shared

from .conftest import SCENARIOS

#: a CSTR with three rival models: a joint JSDR NLP small enough to compile in seconds
SMALL = {
    "name": "t_small",
    "case": "cstr",
    "method": "paper",
    "cycles": 6,
    "covariance": {"estimate": {"observations": 40}},
    "plant": {
        "models": {
            "M11": {"family": 1, "k1": 0.75, "k2": 1.2},
            "M13": {"family": 1, "k1": 0.75, "k2": 1.5},
            "M31": {"family": 3, "k1": 0.1295},
        }
    },
}


@pytest.fixture
def profile(monkeypatch, tmp_path):
    """Select a profile (and compile mode) for the runs built after the call; nothing shared leaks in."""

    def select(name: str, compile_mode: str = "off") -> None:
        monkeypatch.setenv("IDOPT_NUMERICS", name)
        monkeypatch.setenv("IDOPT_COMPILE", compile_mode)
        monkeypatch.setenv("IDOPT_CACHE_DIR", str(tmp_path / "cache"))
        shared.clear_all()

    yield select
    shared.clear_all()


def inputs(result) -> np.ndarray:
    return np.array([list(c.u_applied.values()) for c in result.cycles])


@pytest.mark.parametrize(("name", "cycles"), [("cstr_paper", 12), ("subsea_paper", 8)])
def test_fast_profile_follows_the_reference_trajectory(profile, name, cycles):
    profile("reference")
    reference = Run(load_scenario(SCENARIOS / f"{name}.yaml"), algorithm="jsdr", seed=3, cycles=cycles).run()
    profile("fast")
    fast = Run(load_scenario(SCENARIOS / f"{name}.yaml"), algorithm="jsdr", seed=3, cycles=cycles).run()
    assert np.max(np.abs(inputs(fast) - inputs(reference))) < 1e-6
    assert [c.identified for c in fast.cycles] == [c.identified for c in reference.cycles]
    assert fast.numerics["ipopt"]["mu_init"] == 1e-6
    assert "mu_init" not in reference.numerics["ipopt"]


def test_sharing_across_runs_changes_nothing(profile):
    """A second run of a process reuses the first one's solvers, steady states and plant optima."""
    profile("fast")
    one = Run(parse_scenario(SMALL), algorithm="ecm", seed=4)
    first = dumps(one.run(), drop_timings=True)
    two = Run(parse_scenario(SMALL), algorithm="ecm", seed=4)
    assert two.policy.steps.problems[0].nlp._solver is one.policy.steps.problems[0].nlp._solver
    again = dumps(two.run(), drop_timings=True)
    profile("fast")  # and a process that built nothing before
    fresh = dumps(Run(parse_scenario(SMALL), algorithm="ecm", seed=4).run(), drop_timings=True)
    assert first == again == fresh


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler (gcc) installed")
def test_compiled_functions_give_bitwise_the_interpreted_run(profile):
    profile("fast", "off")
    interpreted = Run(parse_scenario(SMALL), algorithm="jsdr", seed=2)
    assert not interpreted.policy.problem.nlp.compiled
    a = dumps(interpreted.run(), drop_timings=True)
    profile("fast", "wait")
    run = Run(parse_scenario(SMALL), algorithm="jsdr", seed=2)
    assert run.policy.problem.nlp.compiled
    b = dumps(run.run(), drop_timings=True)
    assert a == b


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler (gcc) installed")
def test_a_library_is_compiled_once_per_problem_and_machine(profile, tmp_path, monkeypatch):
    profile("fast", "wait")
    Run(parse_scenario(SMALL), algorithm="baseline", seed=1)
    libraries = sorted((tmp_path / "cache").glob("*.so"))
    assert libraries  # the MA problems of the three models and the plant optimum's

    shared.clear_all()  # a new process: only the disk cache is left

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(compiled.subprocess, "Popen", no_compile)
    run = Run(parse_scenario(SMALL), algorithm="baseline", seed=1)
    assert all(p.nlp.compiled for p in run.policy.steps.problems)
    assert sorted((tmp_path / "cache").glob("*.so")) == libraries


def test_without_a_compiler_functions_stay_interpreted_with_one_log_line(profile, monkeypatch, caplog):
    profile("fast", "wait")
    monkeypatch.setattr(compiled, "compiler", lambda: None)
    monkeypatch.setattr(compiled, "_said", set())
    with caplog.at_level(logging.WARNING, logger="idopt.model.compiled"):
        run = Run(parse_scenario(SMALL), algorithm="ecm", seed=1)
        record = run.step()
    assert record.solver.status == "ok"
    assert not any(p.nlp.compiled for p in run.policy.steps.problems)
    lines = [r for r in caplog.records if r.name == "idopt.model.compiled"]
    assert len(lines) == 1 and "no C compiler" in lines[0].getMessage()


def test_a_bad_profile_name_is_refused(monkeypatch):
    monkeypatch.setenv("IDOPT_NUMERICS", "turbo")
    with pytest.raises(numerics.NumericsError, match="IDOPT_NUMERICS='turbo'"):
        numerics.current()
