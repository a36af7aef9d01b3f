"""A study's motion: its move list, or its cell of parallel sequences (each sequence's moves, offsets and
precedence), each move a positioning command, a CSP setpoint stream or a path move."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.bus import regeneration_credit_and_voltage
from ..model.mechanics import Mechanics
from ..model.schema import Table, check_number, short_text
from ..motion.interpolator import Move
from ..motion.limits import MAX_ACCELERATION, MAX_JERK, MIN_ACCELERATION, MIN_JERK, MIN_VELOCITY
from ..motion.path_moves import MAX_WAYPOINTS, TIMINGS, PathPlan
from ..motion.sequences import Sequence, schedule_cell
from ..motion.setpoints import INTERPOLATIONS, read_stream
from .files import MAX_FREE_ORDER, MAX_MOVES, StudyTable, check_name, data_file
from .types import Axis, SimulationSettings


def read_motion(top: StudyTable, sim_t: Table, axes: list[Axis], mechanics: Mechanics,
                 simulation: SimulationSettings, buses, file: str) -> tuple[tuple, tuple]:
    """The move list, or the cell's sequences; a periodic move list is one sequence."""
    if top.has("sequences"):
        if top.has("moves"):
            raise top.error("moves", "a study has either one move list (moves) or parallel sequences (sequences); "
                            "allowed: one of them")
        if simulation.cycle_time_s is None:
            raise sim_t.error("cycle_time_s", "missing; a study with sequences runs periodically and needs the cell "
                              "cycle time [s]")
        return _read_sequences(top, axes, mechanics, simulation, buses)
    moves = tuple(_read_moves(top, axes, mechanics, simulation.bus_cycle_s, buses))
    sequences: tuple[Sequence, ...] = ()
    if simulation.cycle_time_s is not None:      # periodic operation of a plain move list: one sequence
        sequences = (Sequence("moves", tuple(a.name for a in axes), simulation.start_delay_s,
                              tuple(range(len(moves))), tuple(str(k) for k in range(len(moves))),
                              (None,) * len(moves)),)
        _check_periodic(top.file_of("moves") if top.has("moves") else file, "moves", sequences[0], moves, axes)
    return moves, sequences


class SequenceTable(Table):
    """A sequence's table, read by _read_moves like the study's top level."""

    def __init__(self, data, file: str, path: str, base: Path):
        super().__init__(data, file, path)
        self._base = base

    def file_of(self, name: str) -> str:
        """The file that defined the top-level table ``name`` (``extends``), else this one."""
        return self.file

    def base_of(self, name: str) -> Path:
        """The folder relative data-file paths in the table ``name`` start from."""
        return self._base


def _read_sequences(top, axes: list[Axis], mechanics: Mechanics, simulation: SimulationSettings, buses):
    """``[sequences.<name>]``: axes, offset_s and ``[[sequences.<name>.moves]]`` (moves as in the move list, plus
    ``name``, ``after = "<sequence>.<move index or name>"`` and ``after_delay_s``). Returns the flat move list
    and the sequences (sequences.py)."""
    all_t = top.table("sequences")
    if not all_t.keys():
        raise all_t.error("", "at least one sequence is required")
    names = [a.name for a in axes]
    owner: dict[str, str] = {}
    moves: list[Move] = []
    raw = []
    for seq_name in all_t.keys():
        check_name(all_t, seq_name, "sequence")
        data = all_t.raw(seq_name)
        if not isinstance(data, dict):
            raise all_t.error(seq_name, "must be a table with axes, offset_s and moves")
        st = SequenceTable(data, top.file_of("sequences"), all_t.field(seq_name), top.base_of("sequences"))
        seq_axes = st.raw("axes")
        if not isinstance(seq_axes, list) or not seq_axes or any(a not in names for a in seq_axes) \
                or len(set(seq_axes)) != len(seq_axes):
            raise st.error("axes", f"is {short_text(seq_axes)}; allowed: a list of distinct axis names ({', '.join(names)})")
        for a in seq_axes:
            if a in owner:
                raise st.error("axes", f"axis {a} is already in sequence {owner[a]}; allowed: each axis in one sequence")
            owner[a] = seq_name
        offset = st.number("offset_s", 0.0, ge=0.0, lt=simulation.cycle_time_s)
        free_names = st.raw("free_order", [])
        links: list[tuple[str, str | None, float]] = []
        seq_moves = _read_moves(st, axes, mechanics, simulation.bus_cycle_s, buses, sequence_fields=links)
        for k, move in enumerate(seq_moves):
            strangers = [a for a in move.targets if a not in seq_axes]
            if strangers:
                raise InputError(st.file, f"{st.field('moves')}[{k}]", f"moves axis {strangers[0]}, which is not in "
                                 f"this sequence ({', '.join(seq_axes)}); allowed: the sequence's own axes")
        free = _free_order(st, free_names, [l[0] for l in links])
        st.finish()
        first = len(moves)
        moves.extend(seq_moves)
        raw.append((st, seq_name, tuple(seq_axes), offset, tuple(range(first, len(moves))), links, free))
    # resolve "after" to flat indices
    index = {}
    free_sequences = {seq_name for st, seq_name, _, _, flat, links, free in raw if free}
    for st, seq_name, _, _, flat, links, free in raw:
        for i, (k, (move_name, _, _)) in enumerate(zip(flat, links)):
            index[(seq_name, str(i))] = k
            index[(seq_name, move_name)] = k
    sequences = []
    for st, seq_name, seq_axes, offset, flat, links, free in raw:
        after = _precedence(st, links, index, free_sequences, list(all_t.keys()))
        sequence = Sequence(seq_name, seq_axes, offset, flat, tuple(l[0] for l in links), tuple(after), free)
        _check_periodic(st.file, st.path, sequence, moves, axes)
        sequences.append(sequence)
    all_t.finish()
    # precedence without cycles, checked now (the schedule itself needs the moves' durations: at planning)
    schedule_cell(sequences, [0.0] * len(moves), [0.0] * len(moves), simulation.bus_cycle_s, top.file_of("sequences"))
    return tuple(moves), tuple(sequences)


def _free_order(st: Table, free_names, names_here: list[str]) -> tuple[int, ...]:
    """``free_order``: two or more distinct names of the sequence's moves (names, not indices), at most
    MAX_FREE_ORDER; their positions in the sequence."""
    if not isinstance(free_names, list) or len(free_names) == 1 or len(set(map(str, free_names))) != len(free_names) \
            or any(not isinstance(f, str) or f not in names_here for f in free_names):
        raise st.error("free_order", f"is {short_text(free_names)}; allowed: two or more distinct names of this "
                       f"sequence's moves ({', '.join(names_here)})")
    if any(f.isdigit() for f in free_names):
        raise st.error("free_order", "names a move by its index; allowed: moves with a name (name = \"...\", not "
                       "digits only), which stays the same when the order changes")
    if len(free_names) > MAX_FREE_ORDER:
        raise st.error("free_order", f"has {len(free_names)} moves; allowed: at most {MAX_FREE_ORDER} "
                       f"({math.factorial(MAX_FREE_ORDER)} orders)")
    return tuple(sorted(names_here.index(f) for f in free_names))


def _precedence(st: Table, links: list, index: dict, free_sequences: set[str],
                sequence_names: list[str]) -> list[tuple[int, float] | None]:
    """Each move's ``after = "<sequence>.<move>"`` as (the flat index of the move it waits for, the delay [s]),
    or None."""
    after: list[tuple[int, float] | None] = []
    for i, (_, text, delay) in enumerate(links):
        if text is None:
            after.append(None)
            continue
        field = f"{st.field('moves')}[{i}].after"
        seq_part, _, move_part = text.partition(".")
        if seq_part not in sequence_names:
            raise InputError(st.file, field, f"is {short_text(text)}: no sequence {seq_part!r}; allowed: "
                             f"\"<sequence>.<move index or name>\" of the sequences {', '.join(sequence_names)}")
        if (seq_part, move_part) not in index:
            raise InputError(st.file, field, f"is {short_text(text)}: sequence {seq_part} has no move {move_part!r}")
        if seq_part in free_sequences and move_part.isdigit():
            raise InputError(st.file, field, f"is {short_text(text)}: sequence {seq_part} has a free order, so its moves "
                             "are named by name, not by index; allowed: \"<sequence>.<move name>\"")
        after.append((index[(seq_part, move_part)], delay))
    return after


def _check_periodic(file: str, field: str, sequence: Sequence, moves, axes: list[Axis]) -> None:
    """A cycle that repeats: the sequence ends each of its axes where it starts."""
    position = {a.name: a.initial_position for a in axes}
    for k in sequence.moves:
        position.update(moves[k].targets)
    for a in axes:
        if a.name in sequence.axes and abs(position[a.name] - a.initial_position) > 1e-6:
            raise InputError(file, field, f"ends axis {a.name} at {position[a.name]:.6g} rad but starts it at "
                             f"{a.initial_position:.6g} rad; allowed: moves that return every axis to its start (the "
                             "cycle repeats)")


def _read_stream_move(mt: Table, axes: list[Axis], mechanics: Mechanics, bus_cycle_s: float, base: Path) -> Move:
    """A CSP move: ``setpoints`` names a CSV stream (setpoints.py), ``interpolation`` the drive's fine
    interpolation; no targets or limits (the stream is the motion)."""
    for name in ("targets_rad", "max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3", "synchronized"):
        if mt.has(name):
            raise mt.error(name, "a move with setpoints (CSP) is its stream; allowed: setpoints, interpolation, "
                           "dwell_s, min_dwell_s")
    path = data_file(mt, "setpoints", "setpoint stream", base)
    interpolation = mt.string("interpolation", "cubic", choices=tuple(INTERPOLATIONS))
    by_name = {a.name: a for a in axes}
    limits = {}
    for a in axes:
        k = mechanics.joint_names.index(a.joint)
        limits[a.name] = (mechanics.lower_limits[k], mechanics.upper_limits[k], a.velocity_limit)
    stream = read_stream(path, mt.field("setpoints"), mt.file, list(by_name), bus_cycle_s, interpolation, limits)
    return _move_of(mt, {name: stream.final(c) for c, name in enumerate(stream.axes)}, axes, stream=stream)


def _move_of(mt: Table, targets: dict[str, float], axes: list[Axis], **motion) -> Move:
    """The move of ``mt`` that streams (``stream`` or ``path`` in ``motion``) to ``targets``: its limits
    (unused) the axes'."""
    by_name = {a.name: a for a in axes}
    defaults = {attr: {name: getattr(by_name[name], attr) for name in targets}
                for attr in ("max_velocity", "max_acceleration", "max_jerk")}
    dwell = mt.number("dwell_s", 0.0, ge=0.0, le=3600.0)
    move = Move(targets=targets, dwell_s=dwell, min_dwell_s=mt.number("min_dwell_s", dwell, ge=0.0, le=dwell),
                max_velocity=defaults["max_velocity"], max_acceleration=defaults["max_acceleration"],
                max_jerk=defaults["max_jerk"], **motion)
    mt.finish()
    return move


def _read_path_move(mt: Table, axes: list[Axis], mechanics: Mechanics, bus_cycle_s: float,
                    start: np.ndarray, buses) -> Move:
    """A path move: ``path = {axes, waypoints_rad}``, timed by ``timing`` (path_moves.py) and streamed in CSP."""
    for name in ("targets_rad", "max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3", "synchronized",
                 "setpoints", "interpolation"):
        if mt.has(name):
            raise mt.error(name, "a path move is timed along its path; allowed: path, timing, duration_s, dwell_s, "
                           "min_dwell_s")
    names = [a.name for a in axes]
    pt = mt.table("path")
    moving = pt.raw("axes", names)
    if not isinstance(moving, list) or not moving or any(a not in names for a in moving) or len(set(moving)) != len(moving):
        raise pt.error("axes", f"is {short_text(moving)}; allowed: a list of distinct axis names ({', '.join(names)})")
    rows = pt.raw("waypoints_rad")
    if not isinstance(rows, list) or not 2 <= len(rows) <= MAX_WAYPOINTS:
        raise pt.error("waypoints_rad", f"allowed: a list of 2 to {MAX_WAYPOINTS} waypoints, each a list of "
                       f"{len(moving)} positions [rad] ({', '.join(moving)})")
    columns = [names.index(a) for a in moving]
    waypoints = np.array([_waypoint(pt, k, row, moving, columns, mechanics) for k, row in enumerate(rows)])
    pt.finish()
    timing = mt.string("timing", "time-optimal", choices=TIMINGS)
    duration = mt.number("duration_s", ge=1e-3, le=3600.0) if mt.has("duration_s") else None
    if duration is None and timing != "time-optimal":
        raise mt.error("duration_s", f"missing; a {timing} timing needs the duration [s]")
    if duration is not None and timing == "time-optimal":
        raise mt.error("duration_s", "only a uniform or energy-optimal timing takes a duration; this move's timing is "
                       "'time-optimal'")
    plan = PathPlan(mt.file, mt.field("path"), tuple(names), tuple(columns), np.array(start, dtype=float), waypoints,
                    timing, duration, mechanics, tuple(axes), bus_cycle_s, *regeneration_credit_and_voltage(buses, moving[0]))
    return _move_of(mt, dict(zip(moving, waypoints[-1].tolist())), axes, path=plan)


def _waypoint(pt: Table, k: int, row, moving: list[str], columns: list[int], mechanics: Mechanics) -> list[float]:
    field = f"{pt.field('waypoints_rad')}[{k}]"
    if not isinstance(row, list) or len(row) != len(moving):
        raise InputError(pt.file, field, f"is {short_text(row)}; allowed: {len(moving)} positions [rad] ({', '.join(moving)})")
    out = []
    for c, value in enumerate(row):
        value = check_number(value, pt.file, f"{field}[{c}]")
        lo, hi = mechanics.lower_limits[columns[c]], mechanics.upper_limits[columns[c]]
        if not lo <= value <= hi:
            raise InputError(pt.file, f"{field}[{c}]", f"is {value:g} rad; allowed: within the joint limits of "
                             f"{moving[c]} [{lo:g}, {hi:g}] rad")
        out.append(value)
    return out


def _read_moves(top: "StudyTable | SequenceTable", axes: list[Axis], mechanics: Mechanics, bus_cycle_s: float, buses=(),
                sequence_fields: list | None = None) -> list[Move]:
    """The move list of ``top``; ``sequence_fields``, when given, receives per move (name, after, after_delay_s),
    the fields a sequence's moves may have besides a move's."""
    moves = []
    tables = top.list_of_tables("moves", [])
    if len(tables) > MAX_MOVES:
        raise InputError(top.file_of("moves"), "moves", f"has {len(tables)} moves; allowed: at most {MAX_MOVES}")
    position = np.array([a.initial_position for a in axes], dtype=float)   # where each move starts
    for k, mt in enumerate(tables):
        if sequence_fields is not None:
            sequence_fields.append(_sequence_fields(mt, k, sequence_fields))
        if mt.has("setpoints"):
            move = _read_stream_move(mt, axes, mechanics, bus_cycle_s, top.base_of("moves"))
        elif mt.has("path"):
            move = _read_path_move(mt, axes, mechanics, bus_cycle_s, position, buses)
        else:
            move = _read_positioning_move(mt, axes, mechanics)
        moves.append(move)
        for name, value in move.targets.items():
            position[[a.name for a in axes].index(name)] = value
    return moves


def _sequence_fields(mt: Table, k: int, earlier: list) -> tuple[str, str | None, float]:
    """A sequence's move's own fields: its name (default its index), ``after`` and ``after_delay_s``."""
    after = mt.string("after") if mt.has("after") else None
    delay = mt.number("after_delay_s", 0.0, ge=0.0, le=3600.0)
    if delay and after is None:
        raise mt.error("after_delay_s", "goes with after = \"<sequence>.<move>\"")
    move_name = mt.string("name", str(k))
    if not move_name or len(move_name) > 100 or not move_name.isprintable() or "." in move_name:
        raise mt.error("name", f"is {short_text(move_name)}; allowed: up to 100 printable characters without '.'")
    if move_name in [f[0] for f in earlier]:     # after = "<sequence>.<name>" would be ambiguous
        raise mt.error("name", f"is {short_text(move_name)}, the name (or index) of another move of this sequence; "
                       "allowed: a name no other move of the sequence has")
    return move_name, after, delay


def _read_positioning_move(mt: Table, axes: list[Axis], mechanics: Mechanics) -> Move:
    """A positioning move: targets within the joint limits, its v/a/j limits per axis (default the axis'), dwell."""
    by_name = {a.name: a for a in axes}
    targets_t = mt.table("targets_rad")
    if not targets_t.keys():
        raise mt.error("targets_rad", "at least one axis target is required")
    targets = {}
    for axis_name in targets_t.keys():
        if axis_name not in by_name:
            raise targets_t.error(axis_name, f"unknown axis; axes are: {', '.join(by_name)}")
        value = targets_t.number(axis_name)
        k = mechanics.joint_names.index(by_name[axis_name].joint)
        lo, hi = mechanics.lower_limits[k], mechanics.upper_limits[k]
        if not lo <= value <= hi:
            raise targets_t.error(axis_name, f"is {value:g} rad; allowed: within the joint limits [{lo:g}, {hi:g}] rad")
        targets[axis_name] = value
    targets_t.finish()
    limits = {attr: _move_limits(mt, key, attr, targets, by_name) for key, attr in (
        ("max_velocity_rad_s", "max_velocity"), ("max_acceleration_rad_s2", "max_acceleration"),
        ("max_jerk_rad_s3", "max_jerk"))}
    dwell = mt.number("dwell_s", 0.0, ge=0.0, le=3600.0)
    move = Move(targets=targets, dwell_s=dwell, synchronized=mt.boolean("synchronized", True),
                min_dwell_s=mt.number("min_dwell_s", dwell, ge=0.0, le=dwell),
                max_velocity=limits["max_velocity"], max_acceleration=limits["max_acceleration"],
                max_jerk=limits["max_jerk"])
    mt.finish()
    return move


def _move_limits(mt: Table, key: str, attr: str, targets: dict[str, float], by_name: dict[str, Axis]) -> dict:
    """One of a positioning move's limit tables (``key``), per moving axis within its documented range."""
    lt = mt.table(key, {})
    values = {}
    for axis_name in targets:
        default = getattr(by_name[axis_name], attr)
        upper = by_name[axis_name].velocity_limit if attr == "max_velocity" else None
        if upper is not None:
            values[axis_name] = lt.number(axis_name, default, ge=MIN_VELOCITY, le=upper * (1 + 1e-12))
        elif attr == "max_acceleration":
            values[axis_name] = lt.number(axis_name, default, ge=MIN_ACCELERATION, le=MAX_ACCELERATION)
        else:
            values[axis_name] = lt.number(axis_name, default, ge=MIN_JERK, le=MAX_JERK)
    for extra in lt.keys():
        if extra not in targets:
            raise lt.error(extra, f"no target for this axis in this move; moving axes: {', '.join(targets)}")
    lt.finish()
    return values
