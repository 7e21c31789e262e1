"""Scenarios for the service: the built-in files of the scenarios folder and uploaded ones (in the database)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from sqlalchemy import select

from idopt.api.db import Database, ScenarioRow
from idopt.errors import Conflict, InvalidInput, Loc, NotFound
from idopt.scenario import Scenario, ScenarioError, ScenarioProblem, parse_scenario
from idopt.scenario.loader import read_scenario_text, resolved_dict
from idopt.settings import Settings


class ScenarioNotFound(NotFound):
    pass


class ScenarioConflict(Conflict):
    pass


def scenario_problems(exc: ScenarioError, prefix: Loc = ()) -> InvalidInput:
    """A scenario's problems as bad fields of a request, under ``prefix`` (where it was given)."""
    return InvalidInput(problems=[((*prefix, *p.loc.split(".")) if p.loc else prefix, p.message) for p in exc.problems])


@dataclass(frozen=True)
class ScenarioSource:
    name: str
    text: str
    source: Literal["builtin", "uploaded"]
    base_dir: str


class ScenarioService:
    def __init__(self, db: Database, settings: Settings) -> None:
        self.db, self.settings = db, settings

    @property
    def folder(self) -> Path:
        return self.settings.scenarios_dir

    def _builtin(self) -> dict[str, Path]:
        return {p.stem: p for p in sorted(self.folder.glob("*.yaml"))}

    def names(self) -> list[ScenarioSource]:
        out = [ScenarioSource(n, p.read_text(), "builtin", str(self.folder)) for n, p in self._builtin().items()]
        with self.db.sessions() as s:
            out += [
                ScenarioSource(r.name, r.text, "uploaded", str(self.folder))
                for r in s.scalars(select(ScenarioRow).order_by(ScenarioRow.name))
            ]
        return out

    def get(self, name: str) -> ScenarioSource:
        path = self._builtin().get(name)
        if path is not None:
            return ScenarioSource(name, path.read_text(), "builtin", str(self.folder))
        with self.db.sessions() as s:
            row = s.scalar(select(ScenarioRow).where(ScenarioRow.name == name))
        if row is None:
            raise ScenarioNotFound(f"no scenario named {name!r}")
        return ScenarioSource(row.name, row.text, "uploaded", str(self.folder))

    def data(self, text: str, source: str) -> dict[str, Any]:
        data = read_scenario_text(text, source)
        if not isinstance(data, dict):
            raise ScenarioError(source, [ScenarioProblem("", "a scenario must be a mapping of fields")])
        return data

    def parse_data(self, data: object, source: str, base_dir: str | Path) -> Scenario:
        """Validated scenario from data, its reference files in the settings' folder; raises ScenarioError."""
        return parse_scenario(data, source, base_dir, self.settings, confine=True)

    def parse(self, text: str, source: str = "upload") -> Scenario:
        """Validated scenario from text; raises ScenarioError."""
        return self.parse_data(self.data(text, source), source, self.folder)

    def describe(self, src: ScenarioSource) -> dict[str, Any]:
        """Summary fields; an invalid scenario (e.g. missing reference files) says why."""
        try:
            sc = self.parse(src.text, src.name)
        except ScenarioError as exc:
            try:  # what the file says it is, so that the list can name it
                data = read_scenario_text(src.text, src.name)
            except ScenarioError:
                data = None
            known = {k: data.get(k) for k in ("case", "method", "description")} if isinstance(data, dict) else {}
            fields: dict[str, list[str]] = {}  # one line per distinct problem, naming every field it concerns
            for p in exc.problems:
                fields.setdefault(p.message, []).append(p.loc or "(top level)")
            return {
                "name": src.name,
                "source": src.source,
                "valid": False,
                **{k: v for k, v in known.items() if isinstance(v, str)},
                "problems": [f"{', '.join(locs)}: {message}" for message, locs in fields.items()],
            }
        return {
            "name": src.name,
            "source": src.source,
            "valid": True,
            "case": sc.case,
            "method": sc.method.value,
            "description": sc.description,
            "algorithm": sc.algorithm.value,
            "cycles": sc.cycles,
            "resolved": resolved_dict(sc),
        }

    def upload(self, text: str, replace: bool = False) -> ScenarioSource:
        """Validate, then store; nothing is stored from a rejected upload."""
        sc = self.parse(text, "upload")
        if sc.name in self._builtin():
            raise ScenarioConflict(f"{sc.name!r} is a built-in scenario; choose another name")
        with self.db.write_lock, self.db.sessions.begin() as s:
            row = s.scalar(select(ScenarioRow).where(ScenarioRow.name == sc.name))
            if row is not None and not replace:
                raise ScenarioConflict(f"scenario {sc.name!r} exists; upload with replace=true to overwrite it")
            if row is None:
                s.add(ScenarioRow(name=sc.name, text=text))
            else:
                row.text = text
        return ScenarioSource(sc.name, text, "uploaded", str(self.folder))
