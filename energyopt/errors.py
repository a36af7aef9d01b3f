"""Exceptions raised by energyopt.

Every error about user input names the file, the field and what is allowed, so
the CLI can print it as one line and exit with status 2.
"""

from __future__ import annotations

import re
from collections.abc import Mapping


class EnergyoptError(Exception):
    """Base class of all energyopt errors."""


#: ``{{name}}`` or ``{{name=value}}`` in a problem's text: a parameter of the call, spelled for its reader
_PARAMETER = re.compile(r"\{\{([A-Za-z_][A-Za-z0-9_]*)(?:=([^{}]*))?\}\}")


def spell(template: str, names: Mapping[str, str] | None = None) -> str:
    """``template`` with its parameter marks spelled: ``{{max_cycle_time_s}}`` as the parameter's name, or as
    ``names[...]`` (the command line's flag); ``{{vary=limits}}`` as ``vary="limits"``, or ``--vary limits``."""
    def one(match: re.Match[str]) -> str:
        name, value = match.group(1), match.group(2)
        if names is not None and name in names:
            return names[name] if value is None else f"{names[name]} {value}"
        return name if value is None else f'{name}="{value}"'
    return _PARAMETER.sub(one, template)


class InputError(EnergyoptError, ValueError):
    """A study, robot, drive or bus file (or an argument of a call) is invalid.

    Parameters
    ----------
    file :
        The file the bad value comes from (in an :class:`ArgumentError`: the parameter of the call).
    field :
        Dotted path of the field inside that file, empty when the file itself is the problem.
    problem :
        What is wrong and what is allowed; ``{{name}}`` / ``{{name=value}}`` mark parameters of the call
        (:func:`spell`): the message names them as Python does, :meth:`spelled` as a command line does.
    """

    def __init__(self, file: str, field: str, problem: str):
        self.file = str(file)
        self.field = field
        self.template = problem
        self.problem = spell(problem)
        where = f"{self.file}: {field}" if field else self.file
        super().__init__(f"{where}: {self.problem}")

    def spelled(self, names: Mapping[str, str]) -> str:
        """The message with each parameter spelled as ``names`` says (a command line's flags)."""
        file = names.get(self.file, self.file)
        where = f"{file}: {self.field}" if self.field else file
        return f"{where}: {spell(self.template, names)}"

    def __reduce__(self):               # it travels back from a worker process whole (a pool would hang else)
        return type(self), (self.file, self.field, self.template)


class ArgumentError(InputError):
    """A bad argument of a library call (``optimise(study, max_cycle_time_s=0)``): names the Python parameter,
    and the dotted field inside it where there is one (``changes``: ``moves.0.dwell_s``). A command line shows
    the same error in its own words (:meth:`spelled` with its table of flags: ``--max-cycle-time``).

    Parameters
    ----------
    parameter :
        The keyword of the call.
    problem :
        What is wrong and what is allowed (parameter marks as in :class:`InputError`).
    field :
        The dotted field inside the argument, if any.
    """

    def __init__(self, parameter: str, problem: str, field: str = ""):
        self.parameter = parameter
        super().__init__(parameter, field, problem)

    def __reduce__(self):
        return ArgumentError, (self.parameter, self.template, self.field)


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
        What to try (parameter marks as in :class:`InputError`).
    """

    def __init__(self, kind: str, move: int | None, solver: str, status: str, hint: str):
        self.kind, self.move, self.solver, self.status, self.hint = kind, move, solver, status, hint
        super().__init__(self.spelled(None))

    def spelled(self, names: Mapping[str, str] | None) -> str:
        """The message with each parameter spelled as ``names`` says (None: as Python names them)."""
        where = f"move {self.move}" if self.move is not None else "the problem"
        what = self.kind if self.kind == "identify" else f"{{{{vary={self.kind}}}}}"
        return spell(f"{what}: {where}: {self.solver} failed ({self.status}); {self.hint}", names)

    def __reduce__(self):               # it travels back from a worker process whole
        return SolverError, (self.kind, self.move, self.solver, self.status, self.hint)
