"""Ablation: walk from the ``as_coded`` method to ``paper`` one decision point at a time.

Both ends are the fully resolved scenarios (every field explicit). Step i copies the ``paper``
values of its fields (docs/method.md's table) into the scenario of step i - 1, so the last step
*is* the paper scenario (``tests/test_ablation.py`` checks it field by field). Each step runs every
algorithm it can affect

* on the **recorded stream** of the original runs (the noise their figures came from; one run,
  because the noise is then not random), and
* on **seeds** 1..N with seeded noise, the same at a seed for every step and algorithm, so a step's
  effect is a paired difference to the step before it.

For the subsea case the start also has the **settings confound** (issue 13): the paper's ECM run
used sigma 0.005 and unfiltered modifiers (K = 1), its JSDR runs sigma 0.01, K_eps 0.75, K_lambda
0.5, each with its own stream. Running every algorithm under both settings and both streams shows
what decided the shutdown cycles of Fig. 9.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

from idopt.scenario import load_scenario
from idopt.scenario.loader import reference_dir, resolved_dict, set_path
from idopt.study.runner import Study, Task


@dataclass(frozen=True)
class Step:
    """One decision point: the fields it sets to the paper's values, and the algorithms it can change."""

    key: str
    decision: str  # row of docs/method.md's table
    label: str
    fields: tuple[str, ...]
    algorithms: tuple[str, ...] = ("baseline", "ecm", "jsdr")


JSDR_STEPS = (
    Step("divergence", "6", "JSDR divergence: pairwise KL -> JS (Eq. 13)", ("jsdr.divergence",), ("jsdr",)),
    Step(
        "units",
        "7",
        "JSDR units: phi raw, KL x 1e-4 -> phi / |phi*|, JS x 1",
        ("jsdr.cost_scale", "jsdr.divergence_weight"),
        ("jsdr",),
    ),
    Step(
        "constraints",
        "9",
        "JSDR constraints: every model, raw bounds -> models with belief >= 1e-3, output bounds",
        ("jsdr.output_bounds", "jsdr.constraint_belief"),
        ("jsdr",),
    ),
    Step("inputs", "15", "JSDR inputs: a copy per model -> one shared input (Eq. 15)", ("jsdr.inputs",), ("jsdr",)),
    Step("alpha", "8", "JSDR alpha rule -> least V*(alpha) over {0.05, 0.95}", ("jsdr.alpha",), ("jsdr",)),
)

#: steps both case studies take the same way
NLP_START = Step("nlp_start", "14", "solver start: noise-free plant state -> each model's own state", ("nlp_start",))
MODEL_STEPS = (
    Step(
        "total_modifier",
        "2",
        "baseline total modifier: squared -> Frobenius norms (Eq. 7)",
        ("baseline.total_modifier",),
        ("baseline",),
    ),
    Step(
        "covariance",
        "3",
        "covariance: recorded matrix -> estimated from 100 observations",
        ("covariance",),
        ("ecm", "jsdr"),
    ),
)

STEPS: dict[str, tuple[Step, ...]] = {
    "subsea": (
        Step(
            "noise",
            "13",
            "noise: additive 0.01 on scaled states -> 0.5 % of the value",
            ("noise.sigma", "noise.relative"),
        ),
        Step(
            "schedule",
            "13",
            "schedules: as-run degradation and square wave, 250 cycles -> Eq. 18, 50-cycle switching, 220 cycles",
            ("plant.degradation", "plant.reservoir_pressure", "cycles", "maintenance.cycle"),
        ),
        Step(
            "feedforward",
            "11",
            "known disturbance: optimize for cycle k -> for cycle k + 1",
            ("feedforward_disturbance",),
        ),
        NLP_START,
        Step(
            "solver_failure", "16", "a failed NLP: stop the run -> hold the input with an alarm", ("on_solver_failure",)
        ),
        *MODEL_STEPS,
        Step(
            "belief",
            "4",
            "belief: skip rule and floor -> Markov chain H -> D1 -> D2, p = 0.02",
            ("belief",),
            ("ecm", "jsdr"),
        ),
        *JSDR_STEPS,
    ),
    "cstr": (
        Step("initial_input", "12", "start: F1 = 10 -> 8 L/min (Table 2)", ("initial_input",)),
        Step(
            "feedforward",
            "11",
            "known disturbance (none in the CSTR: no effect, not run)",
            ("feedforward_disturbance",),
            (),
        ),
        Step("impurity", "10", "impurity C_D,in: true plant -> running mean of the measured C_D", ("plant.impurity",)),
        NLP_START,
        Step(
            "solver_failure",
            "16",
            "a failed NLP: apply IPOPT's returned point (JSDR: stop) -> hold the input with an alarm",
            ("on_solver_failure",),
        ),
        *MODEL_STEPS,
        Step(
            "signs",
            "5",
            "JSDR signs of the modifier and the sensitivity: -1 -> +1",
            ("jsdr.modifier_sign", "jsdr.sensitivity_sign"),
            ("jsdr",),
        ),
        *JSDR_STEPS,
    ),
}

#: fields that name a scenario rather than define it
IDENTITY_FIELDS = ("name", "description", "method", "algorithm", "seed")


@dataclass(frozen=True)
class Setting:
    """A variant of the as-coded start (the settings confound) and the recorded stream per algorithm."""

    key: str
    label: str
    overrides: dict = field(default_factory=dict)


def reference_path(name: str) -> str:
    return str((Path(reference_dir()) / name).resolve())


def get_path(data: dict, path: str):
    node = data
    for key in path.split("."):
        node = node[key]
    return node


def recorded_streams(case: str) -> dict[str, str]:
    """The recorded stream of each algorithm's original run (the stream its figure came from)."""
    if case == "cstr":
        return dict.fromkeys(("baseline", "ecm", "jsdr"), reference_path("noise/cstr_recorded.json"))
    return {
        "baseline": reference_path("noise/subsea_recorded.json"),
        "ecm": reference_path("noise/subsea_recorded.json"),
        "jsdr": reference_path("noise/subsea_jsdr_recorded.json"),
    }


#: the subsea settings of the paper's runs (spec subsea.md section 15, item 3)
SUBSEA_SETTINGS = (
    Setting(
        "jsdr_run_settings", "settings of the paper's baseline and JSDR runs: sigma 0.01, K_eps 0.75, K_lambda 0.5"
    ),
    Setting(
        "ecm_run_settings",
        "settings of the paper's ECM run: sigma 0.005, K_eps = K_lambda = 1",
        {"noise.sigma": 0.005, "filters.k_eps": 1.0, "filters.k_lambda": 1.0},
    ),
)


def endpoints(case: str) -> tuple[dict, dict]:
    """The resolved ``as_coded`` and ``paper`` scenarios of a case (every field explicit).

    The as-coded JSDR start of the subsea case is its recorded run, fixed alpha = 0.95 (the
    original's random-alpha run has no recorded draws here).
    """
    start = resolved_dict(load_scenario(f"{case}_as_coded"))
    end = resolved_dict(load_scenario(f"{case}_paper"))
    for data in (start, end):
        data["noise"]["recorded"] = None
    return start, end


def jsdr_start(case: str, data: dict) -> dict:
    if case != "subsea":
        return data
    data = copy.deepcopy(data)
    data["jsdr"]["alpha"] = {**data["jsdr"]["alpha"], "strata": 0, "values": [0.95]}
    return data


def walk(case: str) -> list[tuple[Step | None, dict]]:
    """(step, scenario data after it) from the as-coded start (step None) to the paper scenario."""
    start, end = endpoints(case)
    out: list[tuple[Step | None, dict]] = [(None, start)]
    current = start
    for step in STEPS[case]:
        current = copy.deepcopy(current)
        for path in step.fields:
            current = set_path(current, path, copy.deepcopy(get_path(end, path)))
        out.append((step, current))
    return out


def unwalked_fields(case: str) -> list[str]:
    """Fields where the end of the walk differs from the paper scenario (should be none)."""
    last = walk(case)[-1][1]
    _, end = endpoints(case)
    return [k for k in sorted(set(last) | set(end)) if k not in IDENTITY_FIELDS and last.get(k) != end.get(k)]


class Ablation(Study):
    """The tasks of an ablation; stored, resumed and run like a study's (``Study.run``).

    Groups are named ``<algorithm> | <step>`` (seeded) and ``<algorithm> | <step> | recorded``;
    a row's ``sweep_value`` is ``{"step": index, "key": step key, "stream": "seeds" | "recorded",
    "setting": key}``.
    """

    def __init__(
        self,
        case: str,
        algorithms: list[str],
        seeds: list[int],
        out_dir: str | Path,
        recorded: bool = True,
        overrides: tuple[tuple[str, object], ...] = (),
        settle: int = 20,
    ):
        if case not in STEPS:
            raise ValueError(f"ablation: unknown case {case!r}; expected one of {list(STEPS)}")
        self.case = case
        self.name = f"{case} ablation"
        self.algorithms = list(algorithms)
        self.seeds = list(seeds)
        self.out_dir = Path(out_dir)
        self.recorded = recorded
        self.overrides = tuple(overrides)
        self.settle = settle
        self.sweep = None
        self.base_dir = str(Path.cwd())
        self.streams = recorded_streams(case)

    def _tasks_of(self, index: int, key: str, setting: str, data: dict, algorithms: list[str]) -> list[Task]:
        out = []
        for path, value in self.overrides:
            data = set_path(data, path, value)
        for alg in algorithms:
            alg_data = jsdr_start(self.case, data) if alg == "jsdr" and not _alpha_walked(index, self.case) else data
            meta = {"step": index, "key": key, "setting": setting}
            group = f"{alg} | {key}" if setting == "walk" else f"{alg} | {setting}"
            if setting != "jsdr_run_settings":  # its seeded runs are the walk's start
                out += [
                    Task(alg_data, self.base_dir, alg, s, group, {**meta, "stream": "seeds"}, self.settle)
                    for s in self.seeds
                ]
            if self.recorded:
                streams = [("recorded", self.streams[alg])]
                if setting != "walk" and self.case == "subsea":  # the confound: every stream
                    streams = [("recorded " + Path(p).stem, p) for p in dict.fromkeys(self.streams.values())]
                for label, stream in streams:
                    if setting == "jsdr_run_settings" and stream == self.streams[alg]:
                        continue  # the walk's as-coded run on the recorded stream is this run
                    rec = set_path(alg_data, "noise.recorded", stream)
                    out.append(
                        Task(rec, self.base_dir, alg, 1, f"{group} | {label}", {**meta, "stream": label}, self.settle)
                    )
        return out

    def tasks(self) -> list[Task]:
        out: list[Task] = []
        for index, (step, data) in enumerate(walk(self.case)):
            if step is None:
                out += self._tasks_of(0, "as_coded", "walk", data, self.algorithms)
                if self.case == "subsea":
                    for setting in SUBSEA_SETTINGS:
                        varied = copy.deepcopy(data)
                        for path, value in setting.overrides.items():
                            varied = set_path(varied, path, value)
                        out += self._tasks_of(0, "as_coded", setting.key, varied, self.algorithms)
                continue
            algs = [a for a in self.algorithms if a in step.algorithms]
            out += self._tasks_of(index, step.key, "walk", data, algs)
        return out

    def describe(self) -> dict:
        """The walk as data (for the report): steps in order with their fields and algorithms."""
        return {
            "case": self.case,
            "steps": [
                {
                    "index": i,
                    "key": s.key if s else "as_coded",
                    "decision": s.decision if s else "-",
                    "label": s.label if s else "as_coded: the original code's method",
                    "fields": list(s.fields) if s else [],
                    "algorithms": list(s.algorithms) if s else list(self.algorithms),
                }
                for i, (s, _) in enumerate(walk(self.case))
            ],
            "settings": [{"key": s.key, "label": s.label, "overrides": s.overrides} for s in SUBSEA_SETTINGS]
            if self.case == "subsea"
            else [],
            "streams": self.streams,
            "seeds": self.seeds,
        }


def _alpha_walked(index: int, case: str) -> bool:
    keys = [s.key for s in STEPS[case]]
    return "alpha" in keys and index >= keys.index("alpha") + 1
