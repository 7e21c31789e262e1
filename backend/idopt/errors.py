"""The errors idopt raises on purpose: one root, and the kinds a user can act on.

Every exception class of the package derives from :class:`IdoptError` through one of the kinds
below. The service maps the kinds to HTTP statuses (``idopt.api.http_errors``); anything else,
including a plain ``ValueError`` from deep inside the numerics, is a bug and a logged 500.

The kinds keep the built-in base that their members always had (``ValueError`` for bad input,
``LookupError`` for a missing thing, ``RuntimeError`` for a failed solve), so code that catches
those, and pydantic validators that turn a ``ValueError`` into a field error, work as before.
"""

from __future__ import annotations

from collections.abc import Sequence

#: where a bad value is: the path of its field, e.g. ("body", "y", "Cc")
Loc = tuple[str | int, ...]


class IdoptError(Exception):
    """Root of every error idopt raises on purpose."""


class BadScenario(IdoptError, ValueError):
    """A scenario, or a file it names (noise, covariance), that cannot be used."""


class InvalidInput(IdoptError, ValueError):
    """Input that is not valid: a request, an observation, a command-line option.

    ``problems`` names the bad fields as (loc, message) pairs when they are known.
    """

    def __init__(self, message: str = "", problems: Sequence[tuple[Loc, str]] = ()) -> None:
        self.problems: list[tuple[Loc, str]] = list(problems)
        super().__init__(message or "; ".join(f"{'.'.join(map(str, loc))}: {msg}" for loc, msg in self.problems))


class NotFound(IdoptError, LookupError):
    """A run, group, alarm or scenario that does not exist."""


class Conflict(IdoptError):
    """A valid request that the current state of its target forbids (an illegal transition)."""


class SolverFailure(IdoptError, RuntimeError):
    """A solve that did not converge where the result is needed (e.g. the plant's steady state)."""


__all__ = ["BadScenario", "Conflict", "IdoptError", "InvalidInput", "Loc", "NotFound", "SolverFailure"]
