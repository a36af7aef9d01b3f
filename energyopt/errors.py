"""Exceptions raised by energyopt.

Every error about user input names the file, the field and what is allowed, so
the CLI can print it as one line and exit with status 2.
"""

from __future__ import annotations


class EnergyoptError(Exception):
    """Base class of all energyopt errors."""


class InputError(EnergyoptError, ValueError):
    """A study, robot, drive or bus file (or an override) is invalid.

    Parameters
    ----------
    file :
        The file the bad value comes from (or ``"--set"`` for a command-line override).
    field :
        Dotted path of the field inside that file, empty when the file itself is the problem.
    problem :
        What is wrong and what is allowed.
    """

    def __init__(self, file: str, field: str, problem: str):
        self.file = str(file)
        self.field = field
        self.problem = problem
        where = f"{self.file}: {field}" if field else self.file
        super().__init__(f"{where}: {problem}")


class SimulationError(EnergyoptError, RuntimeError):
    """The simulation could not be carried out (numerical failure, not a drive fault)."""
