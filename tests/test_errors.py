"""One error hierarchy (idopt/errors.py): every exception class of the package derives from
IdoptError through a user-facing kind, and keeps the built-in base it had."""

import importlib
import inspect
import pkgutil

import idopt
from idopt.errors import BadScenario, Conflict, IdoptError, InvalidInput, NotFound, SolverFailure

KINDS = (BadScenario, InvalidInput, NotFound, Conflict, SolverFailure)


def exception_classes() -> dict[str, type[BaseException]]:
    found = {}
    for info in pkgutil.walk_packages(idopt.__path__, "idopt."):
        if info.name in ("idopt.__main__", "idopt.api.migrations.env"):  # these run when imported
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == info.name:
                found[f"{info.name}.{name}"] = obj
    return found


def test_every_exception_of_the_package_is_an_idopt_error_of_a_kind():
    classes = exception_classes()
    assert len(classes) >= 15  # the kinds, the root, and the classes of the subpackages
    assert {name for name, cls in classes.items() if not issubclass(cls, IdoptError)} == set()
    assert {name for name, cls in classes.items() if cls is not IdoptError and not issubclass(cls, KINDS)} == {
        "idopt.api.migrate.SchemaMismatch",  # a start-up refusal, never an HTTP answer
        "idopt.api.storage.StorageError",  # a start-up refusal, never an HTTP answer
        "idopt.plant.protocol.PlantUnavailable",  # the run holds its cycle and alarms, never an HTTP answer
    }


def test_the_old_names_and_bases_still_hold():
    from idopt import RunError, ScenarioError
    from idopt.api.services.alarms import IllegalTransition
    from idopt.api.services.runs import Conflict as RunsConflict
    from idopt.api.services.runs import InvalidInput as RunsInvalidInput
    from idopt.api.services.runs import NotFound as RunsNotFound
    from idopt.api.services.scenarios import ScenarioConflict, ScenarioNotFound
    from idopt.estimator import CovarianceError
    from idopt.plant import PlantFailure, ReplayError
    from idopt.simulator.noise import RecordedNoiseError

    for cls in (ScenarioError, RunError, ReplayError, RecordedNoiseError, CovarianceError, RunsInvalidInput):
        assert issubclass(cls, ValueError)  # pydantic validators and `except ValueError` still see them
    assert issubclass(PlantFailure, RuntimeError) and issubclass(PlantFailure, SolverFailure)
    assert issubclass(RunsNotFound, LookupError) and issubclass(ScenarioNotFound, NotFound)
    assert issubclass(IllegalTransition, Conflict) and issubclass(ScenarioConflict, RunsConflict)
    assert issubclass(ScenarioError, BadScenario) and issubclass(RunError, InvalidInput)
