"""Reading scenarios: YAML/JSON, method presets, validation with one message per bad field."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import yaml
from pydantic import TypeAdapter, ValidationError

from idopt.cases import CASES, get_case_class
from idopt.errors import BadScenario
from idopt.scenario.presets import deep_merge, preset
from idopt.scenario.schema import Method, Scenario
from idopt.settings import Settings, get_settings

_ADAPTER: TypeAdapter = TypeAdapter(Scenario)


def scenarios_dir(settings: Settings | None = None) -> Path:
    """Folder of named scenarios: ``IDOPT_SCENARIOS_DIR``, else ``scenarios/`` of the repository."""
    return (settings or get_settings()).scenarios_dir


def reference_dir(settings: Settings | None = None) -> Path:
    """Folder of the original code's recorded runs: ``IDOPT_REFERENCE_DIR``, else
    ``../shared/reference`` beside the repository."""
    return (settings or get_settings()).reference_dir


@dataclass(frozen=True)
class ScenarioProblem:
    """One bad field: where it is and what was expected."""

    loc: str
    message: str


class ScenarioError(BadScenario):
    """A scenario that does not validate; ``problems`` has one entry per bad field."""

    def __init__(self, source: str, problems: list[ScenarioProblem]):
        self.source = source
        self.problems = problems
        super().__init__("\n".join(f"{source}: {p.loc or '(top level)'}: {p.message}" for p in problems))


def _loc(parts) -> str:
    # Drop pydantic's union tag (the case name) so paths read as in the file.
    parts = [p for i, p in enumerate(parts) if not (i == 0 and p in CASES)]
    return ".".join(str(p) for p in parts)


def _case_checks(sc) -> list[ScenarioProblem]:
    """Checks that need the case study: names of inputs and models, bounds."""
    case_cls = get_case_class(sc.case)
    case = case_cls.from_parameters(sc.plant)
    out = []
    inputs = {v.name: v for v in case.inputs}
    if set(sc.initial_input) != set(inputs):
        out.append(
            ScenarioProblem(
                "initial_input", f"expected exactly the inputs {sorted(inputs)}, got {sorted(sc.initial_input)}"
            )
        )
    for name, value in sc.initial_input.items():
        v = inputs.get(name)
        if v is not None and not v.lower <= value <= v.upper:
            out.append(ScenarioProblem(f"initial_input.{name}", f"must lie in [{v.lower}, {v.upper}] {v.unit}"))
    if isinstance(sc.probe_step, dict) and set(sc.probe_step) != set(inputs):
        out.append(ScenarioProblem("probe_step", f"expected a step for each input {sorted(inputs)}"))
    for name, v in inputs.items():
        h = sc.probe_step.get(name) if isinstance(sc.probe_step, dict) else sc.probe_step
        span = v.upper - v.lower
        if h is not None and math.isfinite(span) and not 1e-9 * span <= h <= span / 2:
            loc = f"probe_step.{name}" if isinstance(sc.probe_step, dict) else "probe_step"
            out.append(
                ScenarioProblem(
                    loc,
                    f"the step for {name} must lie in [{1e-9 * span:.3g}, {span / 2:.3g}] "
                    f"{v.unit} (half the input's range [{v.lower}, {v.upper}] at most)",
                )
            )
    models = list(case.model_names)
    if isinstance(sc.belief.prior, dict) and set(sc.belief.prior) != set(models):
        out.append(ScenarioProblem("belief.prior", f"expected a probability for each model {models}"))
    tr = sc.belief.transition
    if (
        tr is not None
        and tr.matrix is not None
        and (len(tr.matrix) != len(models) or any(len(r) != len(models) for r in tr.matrix))
    ):
        out.append(ScenarioProblem("belief.transition.matrix", f"must be {len(models)} x {len(models)}"))
    if sc.shutdown is not None and sc.shutdown.model not in models:
        out.append(ScenarioProblem("shutdown.model", f"must be one of {models}"))
    m = sc.maintenance
    if m.after_shutdown is not None and not m.replace_and_continue:
        out.append(ScenarioProblem("maintenance.after_shutdown", "needs replace_and_continue: true"))
    measured = {*inputs, *case.output_names, *(d.name for d in case.disturbances)}
    for name, (lo, hi) in sc.measurement_ranges.items():
        if name not in measured:
            out.append(
                ScenarioProblem(
                    f"measurement_ranges.{name}", f"not a measured variable; expected one of {sorted(measured)}"
                )
            )
        elif not lo < hi:
            out.append(ScenarioProblem(f"measurement_ranges.{name}", "must be [lower, upper] with lower < upper"))
    out += [ScenarioProblem(f"plant.{loc}", msg) for loc, msg in case.check_parameters()]
    return out


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def expand_shorthands(data: dict) -> dict:
    """``jsdr.alpha: 0.95`` (or a list of numbers) means those fixed alphas, without random strata;
    the method's rule and band alphas still apply."""
    jsdr = data.get("jsdr")
    alpha = jsdr.get("alpha") if isinstance(jsdr, dict) else None
    if _is_number(alpha) or (isinstance(alpha, list) and alpha and all(_is_number(a) for a in alpha)):
        fixed = {"values": alpha if isinstance(alpha, list) else [alpha], "strata": 0, "draws": None}
        data = {**data, "jsdr": {**(jsdr or {}), "alpha": fixed}}
    return data


def parse_scenario(
    data: object,
    source: str = "<scenario>",
    base_dir: str | Path = ".",
    settings: Settings | None = None,
    confine: bool = False,
) -> Scenario:
    """Validate scenario data (a mapping) with its method presets; raise :class:`ScenarioError`.
    Reference files resolve in ``settings.reference_dir`` (default: this process's settings).
    ``confine``: the data files it names must lie in ``base_dir``, the scenarios folder or the
    reference folder (the service's scenarios come from its users; a script's are its own)."""
    if not isinstance(data, dict):
        raise ScenarioError(source, [ScenarioProblem("", "a scenario must be a mapping of fields")])
    data = expand_shorthands(data)
    case, method = data.get("case"), data.get("method", Method.paper.value)
    merged = deep_merge(preset(str(case), str(method)), data) if isinstance(case, str) else data
    context = {
        "base_dir": Path(base_dir),
        "reference_dir": reference_dir(settings),
        "roots": [scenarios_dir(settings)],
        "confine": confine,
    }
    try:
        sc = _ADAPTER.validate_python(merged, context=context)
    except ValidationError as exc:
        problems = [ScenarioProblem(_loc(e["loc"]), e["msg"].removeprefix("Value error, ")) for e in exc.errors()]
        raise ScenarioError(source, problems) from None
    problems = _case_checks(sc)
    if problems:
        raise ScenarioError(source, problems)
    return sc


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given if it exists, else ``<scenarios_dir>/<name>.yaml``."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    for suffix in (".yaml", ".yml", ".json"):
        candidate = scenarios_dir() / f"{name_or_path}{suffix}"
        if candidate.is_file():
            return candidate
    raise ScenarioError(
        str(name_or_path), [ScenarioProblem("", f"no scenario file or named scenario in {scenarios_dir()}")]
    )


#: YAML's C parser where PyYAML has it (it does on every platform with wheels)
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: most nodes (scalars, sequences, mappings) and deepest nesting of a scenario text
MAX_NODES = 50_000
MAX_DEPTH = 32


def _at(mark: Any) -> str:  # a yaml Mark (of the C or the Python parser) or None
    return f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""


def check_yaml_events(text: str, source: str) -> None:
    """Refuse what a scenario never needs and what makes YAML expensive or ambiguous, from the
    parser's events (one linear pass, no node is built): aliases (``*name``: an alias bomb
    expands n rows n times), more than ``MAX_NODES`` nodes, nesting deeper than ``MAX_DEPTH``,
    and a key given twice in one mapping (named with its path)."""
    # a stack of [is_mapping, expecting_key, keys seen, current key or index]
    stack: list[list] = []
    nodes = 0

    def fail(loc: str, message: str) -> NoReturn:
        raise ScenarioError(source, [ScenarioProblem(loc, message)])

    def path(extra: object | None = None) -> str:
        parts = [str(frame[3]) for frame in stack if frame[3] is not None]
        return ".".join([*parts, str(extra)] if extra is not None else parts)

    def begin_value() -> None:
        if stack and not stack[-1][0]:  # an item of a sequence
            stack[-1][3] = 0 if stack[-1][3] is None else stack[-1][3] + 1

    def end_value() -> None:
        if stack and stack[-1][0]:
            stack[-1][1] = True  # the mapping expects its next key

    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.AliasEvent):
            fail(
                path(),
                f"{_at(event.start_mark)}YAML aliases (*{event.anchor}) are not accepted in a scenario; "
                f"write the value out",
            )
        if not isinstance(
            event,
            yaml.ScalarEvent
            | yaml.MappingStartEvent
            | yaml.SequenceStartEvent
            | yaml.MappingEndEvent
            | yaml.SequenceEndEvent,
        ):
            continue
        if isinstance(event, yaml.MappingEndEvent | yaml.SequenceEndEvent):
            stack.pop()
            end_value()
            continue
        nodes += 1
        if nodes > MAX_NODES:
            fail("", f"more than {MAX_NODES} YAML nodes; a scenario is far smaller")
        if stack and stack[-1][0] and stack[-1][1]:  # a key of the mapping on top
            frame = stack[-1]
            if not isinstance(event, yaml.ScalarEvent):
                fail(path(), f"{_at(event.start_mark)}mapping keys must be plain names")
            if event.value in frame[2]:
                frame[3] = None
                fail(path(event.value), f"{_at(event.start_mark)}duplicate key {event.value!r}: give each field once")
            frame[2].add(event.value)
            frame[1], frame[3] = False, event.value
            continue
        begin_value()
        if isinstance(event, yaml.ScalarEvent):
            end_value()
            continue
        if len(stack) >= MAX_DEPTH:
            fail(path(), f"{_at(event.start_mark)}nested deeper than {MAX_DEPTH} levels")
        stack.append([isinstance(event, yaml.MappingStartEvent), True, set(), None])


def read_scenario_text(text: str, source: str) -> object:
    """Parse YAML (a superset of JSON) text; a syntax error, an alias, a duplicate key or a text
    too big or too deep (:func:`check_yaml_events`) becomes a ScenarioError."""
    try:
        check_yaml_events(text, source)
        return yaml.load(text, Loader=_Loader)  # a safe loader; aliases were refused above
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise ScenarioError(
            source, [ScenarioProblem("", f"{_at(mark)}not valid YAML: {getattr(exc, 'problem', exc)}")]
        ) from None


def set_path(data: dict, path: str, value) -> dict:
    """A copy of ``data`` with the dotted ``path`` set to ``value`` (creating mappings on the way)."""
    out = copy.deepcopy(data)
    node = out
    keys = path.split(".")
    for key in keys[:-1]:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise ValueError(f"field path {path!r}: {key!r} is not a mapping")
    node[keys[-1]] = value
    return out


def parse_assignment(text: str) -> tuple[str, object]:
    """``FIELD=VALUE`` of ``--set``: a dotted scenario field and a YAML value (``[0.05, 0.95]`` is a
    list). A relative path to an existing file is taken from the current directory, as on any
    command line (a path written in a scenario file is relative to that file)."""
    field, sep, raw = text.partition("=")
    if not sep or not field.strip() or not raw.strip():
        raise ScenarioError("--set", [ScenarioProblem("", f"expected FIELD=VALUE, got {text!r}")])
    value = read_scenario_text(raw, f"--set {field.strip()}")
    if isinstance(value, str) and not value.startswith("reference:") and Path(value).is_file():
        value = str(Path(value).resolve())
    return field.strip(), value


def apply_overrides(data: object, overrides: Sequence[tuple[str, object]], source: str) -> object:
    """``data`` with each (field path, value) set, in order (data that is not a mapping unchanged:
    :func:`parse_scenario` reports it)."""
    for field, value in overrides:
        if not isinstance(data, dict):
            break  # parse_scenario reports the file
        try:
            data = set_path(data, field, value)
        except ValueError as exc:
            raise ScenarioError(source, [ScenarioProblem(field, str(exc))]) from None
    return data


def override_source(source: str, overrides: Sequence[tuple[str, object]]) -> str:
    """How errors name a scenario changed by ``--set``."""
    if not overrides:
        return source
    return f"{source} with " + " ".join(f"--set {f}={json.dumps(v)}" for f, v in overrides)


def load_scenario(name_or_path: str | Path, overrides: Sequence[tuple[str, object]] = ()) -> Scenario:
    """Load a scenario file (YAML or JSON) or a named scenario of :func:`scenarios_dir`, with
    ``overrides`` (dotted field path, value) set on the file's data before validation."""
    path = resolve_scenario_path(name_or_path)
    source = override_source(str(path), overrides)
    data = apply_overrides(read_scenario_text(path.read_text(), str(path)), overrides, source)
    return parse_scenario(data, source, path.parent)


def resolved_dict(sc) -> dict:
    """The fully resolved scenario as JSON-ready data (every preset made explicit)."""
    return json.loads(sc.model_dump_json())
