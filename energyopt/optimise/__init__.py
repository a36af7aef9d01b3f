"""Optimisers, one module per decision kind (limits, sequence, timing, trajectory), one core (core.py), one
registry and dispatcher (registry.py).

The package is also the dispatcher: ``energyopt.optimise(study, vary="limits", objective="energy", ...)`` calls
:func:`energyopt.optimise.registry.optimise`, while ``energyopt.optimise.timing`` stays the module (a module
subclass with ``__call__``; Python allows a module's class to be set since 3.5).
"""

import sys
import types

from .registry import KINDS, optimise as _optimise


class _DispatchingPackage(types.ModuleType):
    def __call__(self, study, vary: str = "limits", objective: str = "energy", **options):
        return _optimise(study, vary=vary, objective=objective, **options)


sys.modules[__name__].__class__ = _DispatchingPackage

__all__ = ["KINDS"]
