"""Reading scenarios: YAML/JSON, method presets, validation with one message per bad field."""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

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
        out.append(ScenarioProblem("initial_input", f"expected exactly the inputs {sorted(inputs)}, "
                                                    f"got {sorted(sc.initial_input)}"))
    for name, value in sc.initial_input.items():
        v = inputs.get(name)
        if v is not None and not v.lower <= value <= v.upper:
            out.append(ScenarioProblem(f"initial_input.{name}", f"must lie in [{v.lower}, {v.upper}] {v.unit}"))
    if isinstance(sc.probe_step, dict) and set(sc.probe_step) != set(inputs):
        out.append(ScenarioProblem("probe_step", f"expected a step for each input {sorted(inputs)}"))
    models = list(case.model_names)
    if isinstance(sc.belief.prior, dict) and set(sc.belief.prior) != set(models):
        out.append(ScenarioProblem("belief.prior", f"expected a probability for each model {models}"))
    tr = sc.belief.transition
    if tr is not None and tr.matrix is not None and (
            len(tr.matrix) != len(models) or any(len(r) != len(models) for r in tr.matrix)):
        out.append(ScenarioProblem("belief.transition.matrix", f"must be {len(models)} x {len(models)}"))
    if sc.shutdown is not None and sc.shutdown.model not in models:
        out.append(ScenarioProblem("shutdown.model", f"must be one of {models}"))
    m = sc.maintenance
    if m.after_shutdown is not None and not m.replace_and_continue:
        out.append(ScenarioProblem("maintenance.after_shutdown", "needs replace_and_continue: true"))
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


def parse_scenario(data: object, source: str = "<scenario>", base_dir: str | Path = ".",
                   settings: Settings | None = None) -> Scenario:
    """Validate scenario data (a mapping) with its method presets; raise :class:`ScenarioError`.
    Reference files resolve in ``settings.reference_dir`` (default: this process's settings)."""
    if not isinstance(data, dict):
        raise ScenarioError(source, [ScenarioProblem("", "a scenario must be a mapping of fields")])
    data = expand_shorthands(data)
    case, method = data.get("case"), data.get("method", Method.paper.value)
    merged = deep_merge(preset(str(case), str(method)), data) if isinstance(case, str) else data
    context = {"base_dir": Path(base_dir), "reference_dir": reference_dir(settings)}
    try:
        sc = _ADAPTER.validate_python(merged, context=context)
    except ValidationError as exc:
        problems = [ScenarioProblem(_loc(e["loc"]), e["msg"].removeprefix("Value error, "))
                    for e in exc.errors()]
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
    raise ScenarioError(str(name_or_path), [ScenarioProblem("", f"no scenario file or named scenario "
                                                                f"in {scenarios_dir()}")])


def read_scenario_text(text: str, source: str) -> object:
    """Parse YAML (a superset of JSON) text; a syntax error becomes a ScenarioError."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise ScenarioError(source, [ScenarioProblem("", f"{where}not valid YAML: "
                                                         f"{getattr(exc, 'problem', exc)}")]) from None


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
