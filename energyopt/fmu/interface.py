"""The FMU's interface: its variables (names, value references, units, meaning) and its modelDescription.xml
(FMI 2.0 co-simulation), from a study (docs/fmu.md).

Per axis ``A``: inputs ``A.position_setpoint_rad`` (CSP, one per bus cycle) and ``A.enable``; outputs the joint
position and velocity, the torque-producing current, the motor's electromagnetic torque, the drive's DC power,
its consumed and recovered energy, the following error, the drive state and fault code (docs/model.md's codes)
and the motor's thermal load (the drive's I^2 t model, 1 = the continuous limit). Per DC link ``L``: voltage,
supply current and power, chopper power, grid energy. Parameters (tunable at initialisation, where they do not
change the compiled model): ``start_time_s`` (when the drives begin to follow the setpoints), per axis the
joint friction, per link its capacitance, the supply's standby and the chopper's thresholds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from .._version import __version__

#: FMI 2.0's base units of the units the FMU uses: (kg, m, s, A, K, mol, cd, rad) exponents
UNITS = {"rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "A": {"A": 1}, "N.m": {"kg": 1, "m": 2, "s": -2},
         "W": {"kg": 1, "m": 2, "s": -3}, "J": {"kg": 1, "m": 2, "s": -2}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
         "s": {"s": 1}, "F": {"kg": -1, "m": -2, "s": 4, "A": 2}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1}, "1": {}}


@dataclass(frozen=True)
class Variable:
    """One variable of the FMU: its name, type ("Real", "Integer", "Boolean"), value reference (per type),
    causality, variability, unit, meaning, start value (inputs and parameters) and ``key``: what the C layer
    reads or writes for it (source.py)."""

    name: str
    type: str
    value_reference: int
    causality: str
    variability: str
    unit: str | None
    description: str
    start: float | int | bool | None
    key: tuple


def _axis_outputs(axis: str) -> list[tuple]:
    return [
        ("position_rad", "Real", "rad", "joint position", ("x", "q")),
        ("velocity_rad_s", "Real", "rad/s", "joint velocity", ("x", "v")),
        ("current_a", "Real", "A", "torque-producing current (rms)", ("x", "i")),
        ("torque_nm", "Real", "N.m", "motor electromagnetic torque", ("torque",)),
        ("power_w", "Real", "W", "the drive's DC power, mean over the last simulation step (> 0 drawn)", ("power",)),
        ("consumed_energy_j", "Real", "J", "energy the drive drew from its DC link", ("x", "e_consumed")),
        ("recovered_energy_j", "Real", "J", "energy the drive returned to its DC link", ("x", "e_recovered")),
        ("following_error_rad", "Real", "rad", "interpolated setpoint less position (0 in a fault)", ("following",)),
        ("motor_thermal_load", "Real", "1", "the drive's I^2 t model of the motor (1 = its continuous limit)",
         ("x", "motor_load")),
        ("drive_state", "Integer", None, "0 disabled, 1 ready, 2 operational, 3 fault", ("x", "drive_state")),
        ("fault_code", "Integer", None, "0 none, 1 following error, 2 overcurrent, 3 overload, 4 overspeed, "
         "5 position limit, 6 undervoltage, 7 overvoltage, 8 stopped by another axis", ("x", "fault_code")),
    ]


def _link_outputs() -> list[tuple]:
    return [
        ("voltage_v", "Real", "V", "DC-link voltage", ("xb", "voltage")),
        ("supply_current_a", "Real", "A", "supply current on the DC side (> 0 into the link)", ("supply_current",)),
        ("supply_power_w", "Real", "W", "grid-side supply power, mean over the last simulation step (> 0 drawn)",
         ("supply_power",)),
        ("chopper_power_w", "Real", "W", "brake chopper power, mean over the last simulation step",
         ("chopper_power",)),
        ("grid_energy_j", "Real", "J", "energy drawn from the mains less energy fed back", ("grid_energy",)),
    ]


def variables(study, start_time_s: float) -> list[Variable]:
    """The FMU's variables for ``study`` (module docstring), value references numbered per type."""
    counters = {"Real": 0, "Integer": 0, "Boolean": 0}
    out: list[Variable] = []

    def add(name, type_, causality, variability, unit, description, start, key):
        out.append(Variable(name, type_, counters[type_], causality, variability, unit, description, start, key))
        counters[type_] += 1
    for k, axis in enumerate(study.axes):
        add(f"{axis.name}.position_setpoint_rad", "Real", "input", "continuous", "rad",
            "CSP position setpoint, joint side, one per bus cycle", float(axis.initial_position), ("setpoint", k))
        add(f"{axis.name}.enable", "Boolean", "input", "discrete", None, "the drive's enable", True, ("enable", k))
    for k, axis in enumerate(study.axes):
        for field, type_, unit, description, key in _axis_outputs(axis.name):
            add(f"{axis.name}.{field}", type_, "output", "discrete" if type_ != "Real" else "continuous", unit,
                description, None, key + (k,))
    for b, bus in enumerate(study.buses):
        for field, type_, unit, description, key in _link_outputs():
            add(f"{bus.name}.{field}", type_, "output", "continuous", unit, description, None, key + (b,))
    add("start_time_s", "Real", "parameter", "fixed", "s", "when the drives begin to follow the setpoints "
        "(operational); before it they hold", float(start_time_s), ("start_time",))
    for k, axis in enumerate(study.axes):
        g = axis.drivetrain.gearbox
        add(f"{axis.name}.joint_coulomb_friction_nm", "Real", "parameter", "fixed", "N.m",
            "the gear's Coulomb friction, joint side", float(g.coulomb_friction_nm), ("pm", "joint_coulomb_nm", k))
        add(f"{axis.name}.joint_viscous_friction_nm_s_per_rad", "Real", "parameter", "fixed", "N.m.s/rad",
            "the gear's viscous friction, joint side", float(g.viscous_friction_nm_s_per_rad),
            ("pm", "joint_viscous_nm_s", k))
    return out + _link_parameters(study, counters)


def _link_parameters(study, counters: dict[str, int]) -> list[Variable]:
    out = []
    for b, bus in enumerate(study.buses):
        fields = [("standby_power_w", "W", "the supply's standby power", bus.supply.standby_power_w, "standby_power"),
                  ("capacitance_f", "F", "the link's whole capacitance (supply, drives and modules; > 0)",
                   bus.capacitance_f, "capacitance")]
        if bus.chopper is not None:
            fields += [("chopper_on_voltage_v", "V", "the brake chopper's switch-on voltage", bus.chopper.on_voltage_v,
                        "chopper_on"),
                       ("chopper_off_voltage_v", "V", "the brake chopper's switch-off voltage",
                        bus.chopper.off_voltage_v, "chopper_off")]
        for field, unit, description, value, name in fields:
            out.append(Variable(f"{bus.name}.{field}", "Real", counters["Real"], "parameter", "fixed", unit,
                                description, float(value), ("pb", name, b)))
            counters["Real"] += 1
    return out


def model_description(study, model_identifier: str, guid: str, items: list[Variable], stop_time_s: float) -> str:
    """modelDescription.xml (FMI 2.0, co-simulation) of the FMU."""
    sim = study.simulation
    used = sorted({v.unit for v in items if v.unit})
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(study.name)} guid="{guid}" '
             f'description={quoteattr("energyopt drive twin of " + study.name)} '
             f'generationTool="energyopt {__version__}" variableNamingConvention="structured" '
             'numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier="{model_identifier}" canHandleVariableCommunicationStepSize="true" '
             'canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" '
             'canBeInstantiatedOnlyOncePerProcess="false" canInterpolateInputs="false" '
             'providesDirectionalDerivative="false"/>',
             *_unit_definitions(used),
             f'  <DefaultExperiment startTime="0.0" stopTime="{stop_time_s!r}" stepSize="{sim.bus_cycle_s!r}"/>',
             '  <ModelVariables>']
    for v in items:
        lines.append(_scalar_variable(v))
    lines += ['  </ModelVariables>', '  <ModelStructure>', '    <Outputs>']
    outputs = [k + 1 for k, v in enumerate(items) if v.causality == "output"]
    lines += [f'      <Unknown index="{k}"/>' for k in outputs]
    lines += ['    </Outputs>', '    <InitialUnknowns>']
    lines += [f'      <Unknown index="{k}"/>' for k in outputs]
    lines += ['    </InitialUnknowns>', '  </ModelStructure>', '</fmiModelDescription>']
    return "\n".join(lines) + "\n"


def _unit_definitions(used: list[str]) -> list[str]:
    """The UnitDefinitions element (FMI 2.0 and 3.0 alike) of the units ``used``, by their SI base units."""
    lines = ['  <UnitDefinitions>']
    for unit in used:
        base = " ".join(f'{k}="{v}"' for k, v in UNITS[unit].items())
        lines.append(f'    <Unit name="{unit}"><BaseUnit {base}/></Unit>' if base else f'    <Unit name="{unit}"/>')
    return lines + ['  </UnitDefinitions>']


def _scalar_variable(v: Variable) -> str:
    attributes = f'name={quoteattr(v.name)} valueReference="{v.value_reference}" causality="{v.causality}" ' \
                 f'variability="{v.variability}" description={quoteattr(v.description)}'
    if v.causality == "output":
        attributes += ' initial="calculated"'
    elif v.causality == "parameter":
        attributes += ' initial="exact"'
    inner = []
    if v.unit and v.type == "Real":
        inner.append(f'unit="{v.unit}"')
    if v.start is not None:
        inner.append(f'start="{_text(v.start)}"')
    return f'    <ScalarVariable {attributes}><{v.type} {" ".join(inner)}/></ScalarVariable>'


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        raise ValueError(f"a start value of {value!r}")
    return repr(float(value))



#: FMI 3.0's names of the types
TYPES_3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def value_references_3(items: list[Variable]) -> dict[str, int]:
    """FMI 3.0's one value-reference space (fmi3.c): the Reals from 0, then the Integers, the Booleans, and
    last the independent variable ``time``."""
    count = {t: sum(1 for v in items if v.type == t) for t in TYPES_3}
    offset = {"Real": 0, "Integer": count["Real"], "Boolean": count["Real"] + count["Integer"]}
    out = {v.name: offset[v.type] + v.value_reference for v in items}
    out["time"] = count["Real"] + count["Integer"] + count["Boolean"]
    return out


def model_description_3(study, model_identifier: str, guid: str, items: list[Variable], stop_time_s: float) -> str:
    """modelDescription.xml (FMI 3.0, co-simulation) of the FMU."""
    sim = study.simulation
    refs = value_references_3(items)
    used = sorted({v.unit for v in items if v.unit} | {"s"})
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="3.0" modelName={quoteattr(study.name)} instantiationToken="{guid}" '
             f'description={quoteattr("energyopt drive twin of " + study.name)} '
             f'generationTool="energyopt {__version__}" variableNamingConvention="structured">',
             f'  <CoSimulation modelIdentifier="{model_identifier}" canHandleVariableCommunicationStepSize="true" '
             'canGetAndSetFMUState="true" canSerializeFMUState="true" canBeInstantiatedOnlyOncePerProcess="false" '
             'providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" '
             'hasEventMode="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false"/>',
             *_unit_definitions(used),
             f'  <DefaultExperiment startTime="0.0" stopTime="{stop_time_s!r}" stepSize="{sim.bus_cycle_s!r}"/>',
             '  <ModelVariables>',
             f'    <Float64 name="time" valueReference="{refs["time"]}" causality="independent" '
             'variability="continuous" unit="s" description="simulated time"/>']
    for v in items:
        attributes = f'name={quoteattr(v.name)} valueReference="{refs[v.name]}" causality="{v.causality}" ' \
                     f'variability="{v.variability}" description={quoteattr(v.description)}'
        attributes += ' initial="calculated"' if v.causality == "output" else \
            ' initial="exact"' if v.causality == "parameter" else ""
        if v.unit and v.type == "Real":
            attributes += f' unit="{v.unit}"'
        if v.start is not None:
            attributes += f' start="{_text(v.start)}"'
        lines.append(f'    <{TYPES_3[v.type]} {attributes}/>')
    lines += ['  </ModelVariables>', '  <ModelStructure>']
    outputs = [refs[v.name] for v in items if v.causality == "output"]
    lines += [f'    <Output valueReference="{r}"/>' for r in outputs]
    lines += [f'    <InitialUnknown valueReference="{r}"/>' for r in outputs]
    lines += ['  </ModelStructure>', '</fmiModelDescription>']
    return "\n".join(lines) + "\n"
