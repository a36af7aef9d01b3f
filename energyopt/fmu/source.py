"""The FMU's C: the model's constants (the study's initial states and parameter matrices, its timing, the
variables' tables), the closed-loop step's kernels (sim/lanes.py: the arithmetic ``energyopt simulate`` runs),
a kernel of the supply current (model/bus.supply_flow, the formula simulate's results use), the FMU's core
(core.c: the interpolation, the step, the outputs) and an FMI layer (fmi2.c or fmi3.c), beside this file."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..model.bus import BP, BS, BUS_PARAMS, supply_flow
from ..model.losses import CASADI
from ..motion.setpoints import INTERPOLATIONS
from ..sim.closed_loop import FAULT_CODES, P, PARAMS, REF_CHANNELS, S, STATE
from ..sim.lanes import kernel_source, step_kernels_source
from ..sim.setup import study_setup
from .interface import Variable

KINDS = {"setpoint": "K_SETPOINT", "enable": "K_ENABLE", "x": "K_X", "xb": "K_XB", "torque": "K_TORQUE",
         "power": "K_POWER", "following": "K_FOLLOWING", "supply_current": "K_SUPPLY_CURRENT",
         "supply_power": "K_SUPPLY_POWER", "chopper_power": "K_CHOPPER_POWER", "grid_energy": "K_GRID_ENERGY",
         "start_time": "K_START_TIME", "pm": "K_PM", "pb": "K_PB"}


def interpolation_of(study) -> str:
    """The drive's CSP interpolation: the study's streams' (one kind for all), cubic where it has none."""
    kinds = {m.stream.interpolation for m in study.moves if m.stream is not None}
    return kinds.pop() if len(kinds) == 1 else "cubic"


def _array(name: str, values, kind: str = "double") -> str:
    values = list(values)
    if kind == "double":
        body = ", ".join(float(v).hex() for v in values) or "0"
    elif kind == "string":
        body = ", ".join('"' + str(v).replace('"', "'") + '"' for v in values) or '""'
        return f"static const char* const {name}[] = {{{body}}};\n"
    else:
        body = ", ".join(str(v) for v in values) or "0"
    return f"static const {kind} {name}[] = {{{body}}};\n"


def supply_current_source(study) -> str:
    """C of ``energyopt_supply_current(voltage[nb], load[nb], pb) -> current[nb]``: bus.supply_flow per link."""
    nb = len(study.buses)
    voltage, load = ca.SX.sym("voltage", nb), ca.SX.sym("load", nb)
    pb = ca.SX.sym("pb", len(BUS_PARAMS), nb)
    currents = [supply_flow(CASADI, bus.supply.type, voltage[b], load[b],
                            {name: pb[k, b] for k, name in enumerate(BUS_PARAMS)})[0] for b, bus in enumerate(study.buses)]
    fn = ca.Function("energyopt_supply_current", [voltage, load, pb], [ca.vertcat(*currents)])
    return kernel_source(fn, "energyopt_supply_current", frozenset(), 1)


def _index(study, v: Variable) -> tuple[str, int]:
    """A variable's kind and index in the C layer's arrays (column-major, as the step takes them)."""
    n, nb = len(study.axes), len(study.buses)
    kind, *rest = v.key
    if kind == "x":
        return KINDS[kind], rest[1] + n * S[rest[0]]
    if kind == "xb":
        return KINDS[kind], rest[1] + nb * BS[rest[0]]
    if kind == "pm":
        return KINDS[kind], P[rest[0]] + len(PARAMS) * rest[1]
    if kind == "pb":
        return KINDS[kind], BP[rest[0]] + len(BUS_PARAMS) * rest[1]
    return KINDS[kind], rest[0] if rest else 0


def constants(study, items: list[Variable], guid: str, start_time_s: float, mechanics_sizes: list[int]) -> str:
    """The C constants the FMI layer reads (fmi2.c's names); ``mechanics_sizes``: of the mechanics' outputs."""
    setup = study_setup(study)
    sim = study.simulation
    n, nb = len(study.axes), len(study.buses)
    reals = [v for v in items if v.type == "Real"]
    integers = [v for v in items if v.type == "Integer"]
    lines = [f"#define N_AXES {n}", f"#define N_BUSES {nb}", f"#define NSTATE {len(STATE)}",
             f"#define NBSTATE {setup.initial_bus_state.shape[1]}", f"#define NREF {REF_CHANNELS}",
             f"#define NP {len(PARAMS)}", f"#define NBP {len(BUS_PARAMS)}", f"#define NPM {len(PARAMS) * n}",
             f"#define NPB {len(BUS_PARAMS) * nb}", f"#define NY {2 * n}", f"#define SUBSTEPS {sim.substeps}",
             f"#define STEPS_PER_BUS {int(round(sim.bus_cycle_s / sim.step_s))}",
             f"#define N_MECHANICS {len(mechanics_sizes)}",
             f"#define MECHANICS_DECLARATIONS {' '.join(f'double m{k}[{size}];' for k, size in enumerate(mechanics_sizes))}",
             f"#define MECHANICS_RESULTS {', '.join(f'm{k}' for k in range(len(mechanics_sizes)))}",
             f"#define CUBIC {1 if interpolation_of(study) == 'cubic' else 0}",
             f"#define N_REALS {len(reals)}", f"#define N_INTEGERS {len(integers)}", f'#define GUID "{guid}"',
             f"static const double H = {sim.substep_s.hex()};", f"static const double STEP = {sim.step_s.hex()};",
             f"static const double BUS = {sim.bus_cycle_s.hex()};",
             f"static const double LATENCY = {(INTERPOLATIONS[interpolation_of(study)] * sim.bus_cycle_s).hex()};",
             f"static const double START_TIME = {float(start_time_s).hex()};"]
    lines += [f"#define S_{name.upper()} {S[name]}" for name in ("q", "i", "drive_state", "fault_code", "e_consumed",
                                                                 "e_recovered")]
    lines += [f"#define BS_{name.upper()} {BS[name]}" for name in ("voltage", "e_import", "e_export", "e_chopper")]
    lines += [f"#define P_TORQUE_CONSTANT {P['torque_constant']}", f"#define PB_STANDBY {BP['standby_power']}",
              f"#define PB_CAPACITANCE {BP['capacitance']}", f"#define PB_INVERSE_CAPACITANCE {BP['inverse_capacitance']}",
              f"#define PB_VOLTAGE_GAIN {BP['voltage_gain']}"]
    text = "\n".join(lines) + "\n" + f"enum {{ {', '.join(KINDS.values())} }};\n"
    text += _array("X0", setup.initial_state.flatten(order="F")) + _array("XB0", setup.initial_bus_state.flatten(order="F"))
    text += _array("PM0", setup.parameter_matrix.flatten(order="F"))
    text += _array("PB0", setup.bus_parameters.flatten(order="F"))
    text += _array("MEMBERSHIP", np.asarray(setup.membership, dtype=float).flatten(order="F"))
    text += _array("SETPOINT0", [a.initial_position for a in study.axes])
    text += _array("REAL_KIND", [_index(study, v)[0] for v in reals], "int")
    text += _array("REAL_INDEX", [_index(study, v)[1] for v in reals], "int")
    text += _array("REAL_NAMES", [v.name for v in reals], "string")
    text += _array("INTEGER_INDEX", [_index(study, v)[1] for v in integers], "int")
    text += _array("AXIS_NAMES", study.axis_names, "string")
    text += _array("LINK_NAMES", [bus.name for bus in study.buses], "string")
    text += _array("FAULT_NAMES", ["none"] + [FAULT_CODES.get(k, "unknown") for k in range(1, 9)], "string")
    return text


def c_source(study, items: list[Variable], guid: str, start_time_s: float, fmi: int = 2) -> str:
    """The FMU's whole C source: kernels, constants, the core (core.c) and the FMI ``fmi``.0 layer (fmi2.c,
    fmi3.c)."""
    supply_types = tuple(bus.supply.type for bus in study.buses)
    kernels, sizes = step_kernels_source(study.mechanics.symbolic, study.simulation.substeps, supply_types,
                                         study.simulation.integrator, lanes=1)
    here = Path(__file__).parent
    layer = (here / "core.c").read_text() + (here / f"fmi{fmi}.c").read_text()
    return (f"/* energyopt FMU of the study {study.name!r} (generated; docs/fmu.md) */\n" + kernels
            + supply_current_source(study) + constants(study, items, guid, start_time_s, sizes) + layer)
