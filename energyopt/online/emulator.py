"""The emulated machine: a study's motion sent as a machine would send it, measured by the same closed loop as the
twin's on the machine's own parameters, with deviations from a time on (friction, resistance, a stuck encoder,
a heavier payload or link) and measurement noise (docs/online.md), for tests and commissioning."""

from __future__ import annotations

import math

import numpy as np

from ..model.bus import BS, BUS_STATE
from ..sim.closed_loop import S
from .protocol import CSP, POSITIONING, Frame, encode
from .twin import Twin


#: a link's energy delivered by its supply on the DC side: grid import less export less the supply's own loss,
#: as weights of the bus state (BUS_STATE)
_LINK_ENERGY = np.array([{"e_import": 1.0, "e_export": -1.0, "e_supply_loss": -1.0}.get(name, 0.0)
                         for name in BUS_STATE])


def emulated_frames(study, *, inject: dict | None = None, noise_a: float = 0.0, seed: int = 0,
                    cycles: int = 1, energy_out: list | None = None, command: str = "csp") -> list[bytes]:
    """The machine, emulated: the study's planned motion streamed as CSP setpoints, one frame per bus cycle,
    followed by the same closed loop as the twin's (a :class:`Twin` on the machine's own parameters), whose
    position, velocity and current are the frame's measurements, with Gaussian current noise ``noise_a``
    [A rms]. ``inject``: a deviation from controller time ``from_s`` [s] (:func:`injected`), e.g.
    ``{"axis": "A2", "friction": 1.3, "from_s": 6.0}``, or a list of them (in time order; at one time a mechanics
    change first). ``cycles`` repeats the study's run. ``energy_out``, when given, receives the machine's net DC
    energy of all its drives after each frame [J] (what a meter would read).
    ``command = "positioning"``: the study's moves as positioning commands instead (mode 1: each move's
    targets and limits, its axes' start toggles flipped when the move starts), the drives interpolating."""
    from ..sim.setup import reference_for
    sim = study.simulation
    ref = reference_for(study)
    per_bus = int(round(sim.bus_cycle_s / sim.substep_s))
    setpoints = ref.position[per_bus::per_bus]
    run_s = len(setpoints) * sim.bus_cycle_s
    names = study.axis_names
    machine = Twin(study, learn_frames=1)
    positioning = np.array([[a.initial_position, a.max_velocity, a.max_acceleration, a.max_jerk] for a in study.axes])
    toggles = np.zeros(len(names), dtype=int)
    pending = []
    rng = np.random.default_rng(seed)
    n, nb = len(study.axes), len(study.buses)
    frames, frozen = [], None
    pending_injections = sorted(([inject] if isinstance(inject, dict) else list(inject or ())),
                                key=lambda d: (d.get("from_s", 0.0), "payload_kg" not in d and "link_mass_kg" not in d))
    active: list[dict] = []
    count = len(setpoints) * cycles
    for f in range(count):
        t = (f + 1) * sim.bus_cycle_s
        for spec in [d for d in pending_injections if t >= d.get("from_s", 0.0)]:
            machine = injected(machine, spec)
            pending_injections.remove(spec)
            active.append(spec)
        if command == "positioning":
            if f % len(setpoints) == 0:               # a new run: its moves, at their command times
                pending = sorted(zip((s + (f // len(setpoints)) * run_s for s in ref.move_starts_s), study.moves),
                                 key=lambda p: p[0])
            _command_moves(pending, t - sim.bus_cycle_s, names, positioning, toggles)
            cmd, modes = positioning.copy(), np.full(n, POSITIONING)
        else:
            cmd, modes = np.column_stack([setpoints[f % len(setpoints)], np.full((n, 3), math.nan)]), np.full(n, CSP)
        frame = Frame(f, t, modes, toggles.copy(), cmd, np.full((n, 3), math.nan), np.full((nb, 2), math.nan))
        frozen = _measured(machine, frame, active, frozen, noise_a, rng)
        frames.append(encode(frame))
        if energy_out is not None:
            energy_out.append(float(np.sum(machine.x[:, S["e_consumed"]] - machine.x[:, S["e_recovered"]])))
    return frames


def _command_moves(pending: list, until_s: float, names: list[str], positioning: np.ndarray,
                   toggles: np.ndarray) -> None:
    """The positioning commands of the moves due by ``until_s``: each moving axis' target and limits, its start
    toggle flipped (in place)."""
    while pending and pending[0][0] <= until_s + 1e-9:
        _, move = pending.pop(0)
        for axis, value in move.targets.items():
            k = names.index(axis)
            positioning[k] = (value, move.max_velocity[axis], move.max_acceleration[axis], move.max_jerk[axis])
            toggles[k] ^= 1


def _measured(machine: Twin, frame: Frame, active: list[dict], frozen: float | None, noise_a: float, rng) -> float | None:
    """The machine advanced by ``frame``, and the frame's measurements filled in: positions (a stuck encoder's
    frozen), velocities, currents with noise, each link's voltage and its supply current on its DC side averaged
    over the frame (the energy the supply delivered into the link over the frame's mean voltage, as a drive's
    filtered DC-link measurement). Returns the stuck encoder's frozen position."""
    delivered0, voltage0 = machine.xb @ _LINK_ENERGY, machine.xb[:, BS["voltage"]].copy()
    machine.advance(frame)
    position = machine.x[:, S["q"]].copy()
    stuck = next((d for d in active if d.get("encoder") == "stuck"), None)
    if stuck is not None:                                   # that axis' measured position frozen
        k = machine.study.axis_names.index(stuck["axis"])
        frozen = float(position[k]) if frozen is None else frozen
        position[k] = frozen
    n = len(position)
    frame.measured = np.column_stack([position, machine.x[:, S["v"]],
                                      machine.x[:, S["i"]] + noise_a * rng.standard_normal(n)])
    voltage = machine.xb[:, BS["voltage"]]
    bus_cycle_s = machine.study.simulation.bus_cycle_s
    supply_current = (machine.xb @ _LINK_ENERGY - delivered0) / (bus_cycle_s * 0.5 * (voltage + voltage0))
    frame.bus = np.column_stack([voltage, supply_current])
    return frozen


#: the step parameters a deviation changes in place (friction, resistance): kept when the mechanics change
_DEVIATED = ("joint_coulomb_nm", "joint_viscous_nm_s", "motor_coulomb_nm", "motor_viscous_nm_s", "resistance")


def injected(machine: Twin, inject: dict) -> Twin:
    """The machine after a deviation: an axis' friction (``friction``: factor on joint and motor Coulomb and
    viscous friction) or winding resistance (``resistance``: factor) changed, its encoder stuck
    (``encoder = "stuck"``, applied to the measurements), or its mechanics changed: the payload's mass
    (``payload_kg``) or a link's (``link_mass_kg`` added to the body ``joint`` moves, at its centre of mass, so
    that the centre of mass stays), where a twin of the changed study takes over the machine's state."""
    from ..sim.closed_loop import P
    if "payload_kg" in inject or "link_mass_kg" in inject:
        other = Twin(_changed_mechanics(machine.study, inject), learn_frames=1)
        other.take_over(machine)
        other.with_parameters({P[name]: machine.pm[P[name]] for name in _DEVIATED})   # deviations applied before stay
        return other
    if "axis" in inject and ("friction" in inject or "resistance" in inject):
        k = machine.study.axis_names.index(inject["axis"])
        names = (_DEVIATED[:4] if "friction" in inject else ()) + (("resistance",) if "resistance" in inject else ())
        changed = {}
        for name in names:
            row = machine.pm[P[name]].copy()
            row[k] *= inject["resistance" if name == "resistance" else "friction"]
            changed[P[name]] = row
        machine.with_parameters(changed)
    return machine


def _changed_mechanics(study, inject: dict):
    """The study with the payload's mass or a link's added mass of ``inject`` (the study as loaded, its --set
    included)."""
    import copy

    from ..study import study_from_document
    document = copy.deepcopy(study.document)
    robot = document.setdefault("robot", {})
    if "payload_kg" in inject:
        robot.setdefault("payload", {})["mass_kg"] = inject["payload_kg"]
    else:
        import pinocchio as pin
        model, joint = study.mechanics.model, inject["joint"]
        added = pin.Inertia(inject["link_mass_kg"], model.inertias[model.getJointId(joint)].lever,
                            np.zeros((3, 3))).toDynamicParameters()
        corrections = robot.setdefault("inertia_corrections", {})
        corrections[joint] = [float(x) for x in np.asarray(corrections.get(joint, np.zeros(10))) + added]
    return study_from_document(document, study.path, study.origins)
