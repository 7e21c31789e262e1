"""Modules imported on first use: commands that never build a model (``idopt --help``,
``idopt validate``, the service's first responses) do not load CasADi.

``from idopt._lazy import casadi as ca`` gives an object whose first attribute access imports
CasADi (under Python's import lock, so also from threads) and then forwards to it.
"""

from __future__ import annotations

import importlib
import types
from typing import TYPE_CHECKING


class LazyModule(types.ModuleType):
    def __init__(self, name: str):
        super().__init__(name)
        self.__dict__["_module"] = None

    def __getattr__(self, attr: str):
        module = self.__dict__["_module"]
        if module is None:
            module = self.__dict__["_module"] = importlib.import_module(self.__name__)
        return getattr(module, attr)


if TYPE_CHECKING:  # checkers see the real module
    import casadi
else:
    casadi = LazyModule("casadi")
