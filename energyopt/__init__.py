"""energyopt: how much energy a motion costs on real servo drives, and how to make it cost less.

Library entry points::

    import energyopt
    study = energyopt.load_study("studies/pick_and_place/study.toml", overrides=["bus.supply_overrides.mains_voltage_v=415"])
    result = energyopt.simulate(study)
    result.summary()["total_energy_j"]
    best = energyopt.optimise(study, vary="limits", objective="energy", seed=0)   # closed-loop verified
    best.savings()["energy_percent"]
"""

from ._version import __version__
from .errors import EnergyoptError, InputError, SimulationError
from .sim.simulate import simulate
from .study import load_study
from . import optimise  # noqa: E402  (the package, callable: energyopt.optimise(study, vary=..., ...))

__all__ = ["__version__", "load_study", "simulate", "optimise", "EnergyoptError", "InputError", "SimulationError"]
