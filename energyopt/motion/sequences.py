"""Parallel sequences of a cell and its periodic cycle.

A cell runs several mechanisms, each a *sequence* that owns its axes and moves them through its own ordered
moves. A sequence's first move starts at its offset inside the cell cycle; each later move after the one
before it has reached its target (read at the next bus cycle) and dwelt, as in a single move list, and, where
it names one, after a move of another sequence has ended plus a minimum delay (``after``, process
precedence). The cycle repeats every ``simulation.cycle_time_s``: a sequence's moves may run past the cycle's
end into the next cycle (they wrap), so every sequence must end where it starts and fit, offset and all, in
one cycle length.

:func:`plan_cycle` gives one cycle of the drives' reference; the simulator runs it cycle after cycle until
the DC links repeat (simulate.py).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from dataclasses import replace as dataclass_replace

import numpy as np

from ..errors import InputError
from .interpolator import Move, Reference, interpolate


@dataclass(frozen=True)
class Sequence:
    """One mechanism's moves: ``moves`` index the study's flat move list, in order; ``names`` name them;
    ``after`` per move: (flat index of the move it waits for, minimum delay [s]) or None."""

    name: str
    axes: tuple[str, ...]
    offset_s: float
    moves: tuple[int, ...]
    names: tuple[str, ...]
    after: tuple[tuple[int, float] | None, ...]
    #: positions (in ``moves``) whose moves may run in any order among themselves (``free_order``)
    free: tuple[int, ...] = ()

    def reordered(self, order: tuple[int, ...]) -> "Sequence":
        """This sequence with the moves at the free positions in ``order`` (a permutation of ``free``)."""
        position = list(range(len(self.moves)))
        for slot, source in zip(self.free, order):
            position[slot] = source
        return dataclass_replace(self, moves=tuple(self.moves[p] for p in position),
                                 names=tuple(self.names[p] for p in position),
                                 after=tuple(self.after[p] for p in position))

    def orders(self) -> list[tuple[int, ...]]:
        """Every order of the free moves (the declared one first)."""
        return list(itertools.permutations(self.free))


def returns_to_start(sequence: Sequence, moves, axes) -> bool:
    """Whether the sequence ends each of its axes where it starts (a cycle that repeats)."""
    position = {a.name: a.initial_position for a in axes}
    for k in sequence.moves:
        position.update(moves[k].targets)
    return all(abs(position[a.name] - a.initial_position) <= 1e-6 for a in axes if a.name in sequence.axes)


def _ceil_to(t: float, grid: float) -> float:
    return math.ceil(t / grid - 1e-9) * grid


def move_durations(axis_names: list[str], initial: np.ndarray, moves: list[Move], sequences, origin: str):
    """Per flat move index: (moving axis indices, the drive's trajectory or stream) of every sequence."""
    out = [None] * len(moves)
    for seq in sequences:
        for k, planned in zip(seq.moves, interpolate(axis_names, initial, [moves[k] for k in seq.moves], origin)):
            out[k] = planned
    return out


def schedule_cell(sequences, durations: list[float], dwells: list[float], bus_cycle_s: float, origin: str):
    """Start and end of every move [s from the cycle start] (flat order), in dependency order: a sequence's
    first move at its offset, the others after the move before (at the next bus cycle) and its dwell, and
    after their ``after`` move's end plus its delay; each start on a bus cycle. Raises InputError for a
    dependency cycle."""
    starts, ends = [None] * len(durations), [None] * len(durations)
    previous = {}
    for seq in sequences:
        for i, k in enumerate(seq.moves):
            previous[k] = seq.moves[i - 1] if i else None
    offset = {k: seq.offset_s for seq in sequences for k in seq.moves}
    after = {k: dep for seq in sequences for k, dep in zip(seq.moves, seq.after)}
    pending = set(range(len(durations)))
    while pending:
        ready = [k for k in sorted(pending) if (previous[k] is None or ends[previous[k]] is not None)
                 and (after[k] is None or ends[after[k][0]] is not None)]
        if not ready:
            names = {k: f"{seq.name}.{seq.names[i]}" for seq in sequences for i, k in enumerate(seq.moves)}
            raise InputError(origin, "sequences", "the moves " + ", ".join(names[k] for k in sorted(pending))
                             + " wait for each other in a cycle (after = ...); allowed: precedence without cycles")
        for k in ready:
            p = previous[k]
            t = offset[k] if p is None else _ceil_to(_ceil_to(ends[p], bus_cycle_s) + dwells[p], bus_cycle_s)
            if after[k] is not None:
                j, delay = after[k]
                t = max(t, _ceil_to(ends[j], bus_cycle_s) + delay)
            starts[k] = _ceil_to(t, bus_cycle_s)
            ends[k] = starts[k] + durations[k]
            pending.discard(k)
    return starts, ends


def check_cycle(sequences, starts, ends, dwells, cycle_time_s: float, origin: str) -> None:
    """Every sequence fits in one cycle: from its first move's start to its last move's end and dwell (its
    next cycle's first move starts one cycle time after its first)."""
    for seq in sequences:
        if not seq.moves:
            continue
        last = seq.moves[-1]
        span = ends[last] + dwells[last] - starts[seq.moves[0]]
        if span > cycle_time_s + 1e-9:
            raise InputError(origin, f"sequences.{seq.name}", f"its moves and dwells take {span:.4f} s from its first "
                             f"move's start, waits included; allowed: at most simulation.cycle_time_s "
                             f"({cycle_time_s:g} s), the cycle repeats")


def plan_cycle(study) -> Reference:
    """One cycle of the drives' reference at the controller cycle, every move placed at its start modulo the
    cycle time (a move that runs past the cycle's end continues at its start)."""
    sim = study.simulation
    T = sim.cycle_time_s
    names = study.axis_names
    initial = np.array([a.initial_position for a in study.axes], dtype=float)
    moves = list(study.moves)
    planned = move_durations(names, initial, moves, study.sequences, str(study.path))
    durations = [p[1].duration for p in planned]
    dwells = [m.dwell_s for m in moves]
    starts, ends = schedule_cell(study.sequences, durations, dwells, sim.bus_cycle_s, str(study.path))
    check_cycle(study.sequences, starts, ends, dwells, T, str(study.path))
    sample = sim.substep_s
    n_samples = int(round(T / sample))
    t = np.arange(n_samples) * sample
    n = len(names)
    pos = np.tile(initial, (n_samples, 1))
    vel = np.zeros((n_samples, n))
    acc = np.zeros((n_samples, n))
    target = pos.copy()
    for seq in study.sequences:
        if not seq.moves:
            continue
        first = starts[seq.moves[0]]                  # the phase from the first move's start: the whole
        phase = np.mod(t - first, T)                   # sequence lies within one cycle of it (check_cycle)
        relative = np.array([starts[k] - first for k in seq.moves])
        active = np.searchsorted(relative, phase + 1e-12, side="right") - 1     # the move begun last, -1: none yet
        for i, k in enumerate(seq.moves):
            dofs, traj = planned[k]
            mine = active == i
            rel = phase[mine] - relative[i]
            for d, col in enumerate(dofs):
                p, v, a = traj.sample(d, rel)
                pos[mine, col], vel[mine, col], acc[mine, col] = p, v, a
                target[mine, col] = traj.final(d)
    tracking = np.ones(n_samples)
    return Reference(t, pos, vel, acc, tracking, target, np.full(n_samples, -1, dtype=int),
                     tuple(float(np.mod(s, T)) for s in starts),
                     tuple(float(np.mod(s, T) + (e - s)) for s, e in zip(starts, ends)), n_samples * sample)
