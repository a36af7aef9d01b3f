"""The study's ``[standby]`` table: the power-saving mode of each axis in each of its dwells, and of each DC link
while all its drives rest (docs/standby.md).

```toml
[standby.axes]
A2 = ["brake", "drive_off"]     # one mode per dwell of the axis, in the order of the cycle
[standby.links]
bus = ["on", "on"]              # one per rest of the whole link (every drive on it disabled)
```

An axis or link the table leaves out holds (``hold`` / ``on``) in every dwell, as does a dwell past the end of its
list. What the modes do, their transitions and when a dwell is too short for them: energyopt.sim.standby.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..frozen import FrozenDict
from ..model.schema import Table
from .types import Axis

#: an axis' modes in a dwell: position control holds it (today's default); its brake holds it and the power stage
#: stops switching; as brake, and the drive's electronics powered down to their off level
AXIS_MODES = ("hold", "brake", "drive_off")
#: a DC link's modes while every drive on it rests: supply connected; supply disconnected, capacitor bled
LINK_MODES = ("on", "hibernate")
#: the longest list of modes of one axis or link
MAX_DWELLS = 10_000


@dataclass(frozen=True)
class Standby:
    """Per axis and per link the mode of each of its dwells (rests), by name; empty: every axis holds."""

    axes: Mapping[str, tuple[str, ...]] = field(default_factory=FrozenDict)
    links: Mapping[str, tuple[str, ...]] = field(default_factory=FrozenDict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", FrozenDict({k: tuple(v) for k, v in self.axes.items()}))
        object.__setattr__(self, "links", FrozenDict({k: tuple(v) for k, v in self.links.items()}))

    def axis_mode(self, axis: str, dwell: int) -> str:
        """The mode asked for the ``dwell``-th dwell of ``axis`` (``hold`` past the end of its list)."""
        modes = self.axes.get(axis, ())
        return modes[dwell] if dwell < len(modes) else "hold"

    def link_mode(self, link: str, rest: int) -> str:
        """The mode asked for the ``rest``-th rest of DC link ``link`` (``on`` past the end of its list)."""
        modes = self.links.get(link, ())
        return modes[rest] if rest < len(modes) else "on"

    @property
    def active(self) -> bool:
        """Any mode other than holding asked for."""
        return any(m != "hold" for v in self.axes.values() for m in v) or any(
            m != "on" for v in self.links.values() for m in v)

    def to_table(self) -> dict[str, Any]:
        """The ``[standby]`` table of a study document (only what is not the default)."""
        table: dict[str, Any] = {}
        axes = {k: list(v) for k, v in self.axes.items() if any(m != "hold" for m in v)}
        links = {k: list(v) for k, v in self.links.items() if any(m != "on" for m in v)}
        if axes:
            table["axes"] = axes
        if links:
            table["links"] = links
        return table


def _modes(table: Table, name: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    values = table.raw(name)
    if not isinstance(values, list):
        raise table.error(name, f"must be a list of modes, one per dwell; allowed modes: {', '.join(allowed)}")
    if len(values) > MAX_DWELLS:
        raise table.error(name, f"has {len(values)} modes; allowed: at most {MAX_DWELLS}")
    for k, mode in enumerate(values):
        if mode not in allowed:
            raise table.error(f"{name}[{k}]", f"is {mode!r}; allowed: {', '.join(allowed)}")
    return tuple(values)


def _check_axis(table: Table, axis: Axis, modes: tuple[str, ...]) -> None:
    """Resting needs a brake to hold the joint; powering the drive down needs its 24 V data."""
    drivetrain = axis.drivetrain
    for k, mode in enumerate(modes):
        if mode != "hold" and drivetrain.brake is None:
            raise table.error(f"{axis.name}[{k}]", f"is {mode!r}, which needs a holding brake; the axis' motor "
                              f"({drivetrain.motor.origin}) has no [brake] table; allowed here: hold")
        if mode == "drive_off" and drivetrain.control.electronics_power_w == 0.0:
            raise table.error(f"{axis.name}[{k}]", "is 'drive_off', which needs the drive's [control] table (its "
                              "electronics' power and wake time); allowed here: hold, brake")


def _named_modes(table: Table, part: str, names: list[str], allowed: tuple[str, ...],
                 what: str) -> dict[str, tuple[str, ...]]:
    """The lists of modes of ``[standby.<part>]`` by name, each name one of ``names``."""
    if not table.has(part):
        return {}
    sub = table.table(part)
    out = {}
    for name in sub.keys():
        if name not in names:
            raise sub.error(name, f"no such {what}: {', '.join(names)}")
        out[name] = _modes(sub, name, allowed)
    sub.finish()
    return out


def read_standby(top: Table, axes: list[Axis], links: list[str]) -> Standby:
    """The ``[standby]`` table (every axis holding when the study has none), each axis and link named checked."""
    if not top.has("standby"):
        return Standby()
    table = top.table("standby")
    by_name = {a.name: a for a in axes}
    axis_modes = _named_modes(table, "axes", list(by_name), AXIS_MODES, "axis; the study's axes")
    for name, modes in axis_modes.items():
        _check_axis(table.table("axes"), by_name[name], modes)
    link_modes = _named_modes(table, "links", links, LINK_MODES, "DC link; the study's links")
    table.finish()
    return Standby(axis_modes, link_modes)
