"""energyopt: how much energy a motion costs on real servo drives, and how to make it cost less.

A planning script loads a study (by file or by a shipped study's name), changes it, simulates it, compares,
optimises and saves, in SI units throughout (docs/api.md)::

    import energyopt

    study = energyopt.load_study("pick_and_place")                        # a shipped study, from any folder
    heavier = study.with_changes({"robot.payload.mass_kg": 7.0})          # a new, validated study
    result = energyopt.simulate(heavier)
    result.cycle_energy_j                                                  # the cost of one cycle [J]
    result.axes["A2"].peak_current_a                                       # typed totals by axis name [A]
    result.to_dataframe()["A2.current_a"]                                  # time series, time [s] as the index
    best = energyopt.optimise(study, vary="limits", objective="energy", seed=0)   # closed-loop verified
    best.savings.energy_percent
    best.optimised_study.save("optimised.toml")                            # loads back to an equal study

Names: :func:`load_study`, :func:`study_from_dict`, :func:`shipped_studies`, :class:`Study`, :func:`simulate`,
:class:`SimulationResult` (with :class:`AxisSummary`, :class:`BusSummary`, :class:`Fault`), :func:`optimise`,
:class:`OptimisationResult` (with :class:`Savings`, :class:`Decision`), :func:`sweep`, and the errors
:class:`EnergyoptError`, :class:`InputError`, :class:`ArgumentError`, :class:`SimulationError`, :class:`SolverError`.
"""

from ._version import __version__
from .errors import ArgumentError, EnergyoptError, InputError, SimulationError, SolverError
from .study import Study, load_study, shipped_studies, study_from_dict
from .sim.result import AxisSummary, BusSummary, Fault, SimulationResult
from .sim.simulate import simulate
from .optimisers.core import Decision, OptimisationResult, Savings
from .optimisers.registry import optimise
from .sweeps import sweep
from .report import optimisation as _report  # noqa: F401  (registers OptimisationResult.save's writer)

__all__ = ["__version__", "load_study", "study_from_dict", "shipped_studies", "Study", "simulate",
           "SimulationResult", "AxisSummary", "BusSummary", "Fault", "optimise", "OptimisationResult", "Savings",
           "Decision", "sweep", "EnergyoptError", "InputError", "ArgumentError", "SimulationError", "SolverError"]
