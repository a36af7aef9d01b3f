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

    def __reduce__(self):               # it travels back from a worker process whole (a pool would hang else)
        return type(self), (self.file, self.field, self.problem)


class SimulationError(EnergyoptError, RuntimeError):
    """The simulation could not be carried out (numerical failure, not a drive fault)."""


class SolverError(EnergyoptError, RuntimeError):
    """A solver inside an optimiser failed and no verified alternative was left (exit status 1): the study is
    valid, the optimiser could not do its job. Names the decision kind, the move, the solver, its status and
    what to try.

    Parameters
    ----------
    kind :
        The decision kind (``trajectory``, ``timing``, ...).
    move :
        The move's index in the study (None: the whole problem).
    solver :
        ``ipopt``, ``clarabel``, ``toppra``, ``ruckig``, or ``closed loop`` when every candidate faulted.
    status :
        The solver's own status word.
    hint :
        What to try.
    """

    def __init__(self, kind: str, move: int | None, solver: str, status: str, hint: str):
        self.kind, self.move, self.solver, self.status, self.hint = kind, move, solver, status, hint
        where = f"move {move}" if move is not None else "the problem"
        super().__init__(f"--vary {kind}: {where}: {solver} failed ({status}); {hint}")

    def __reduce__(self):               # it travels back from a worker process whole
        return SolverError, (self.kind, self.move, self.solver, self.status, self.hint)
