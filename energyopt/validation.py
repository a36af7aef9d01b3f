"""``energyopt validate``: the simulator against references that are independent of it.

Four groups of cases (names start with the group):

- ``closed_form``: flywheel, pendulum and capacitor results derived by hand from the data files.
- ``mujoco``: a second multibody engine (MuJoCo, loading the same URDF) computes inverse dynamics
  along the closed-loop trajectories of the reference study and of a second KR10 motion.
- ``voraus``: measurements of a real 6-axis robot (voraus-AD sample): the loss parameters of
  energyopt's motor / inverter / standby structure are identified on two cycles and the
  electrical and DC-input energy of the two held-out cycles are predicted.
- ``seed``: the qualitative findings of the seed paper on the reference study.

A case whose optional package or data file is missing is *skipped* (never passed).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import tomli_w

from .errors import InputError
from .paths import resolve, studies_dir

REPO = Path(__file__).resolve().parent.parent
G = 9.81


@dataclass
class Case:
    """One validation case. ``comparison``: ``relative`` (|sim - ref| / |ref| <= tolerance),
    ``greater`` (sim > ref), ``less`` (sim < ref), ``between`` (0 < sim < ref), or ``report``
    (a figure published without a verdict; the note says why no tolerance applies)."""

    name: str
    reference: float | None
    simulated: float | None
    tolerance: float | None
    source: str
    comparison: str = "relative"
    unit: str = ""
    note: str = ""
    skipped: bool = False

    @property
    def relative_error(self) -> float | None:
        """|simulated - reference| / |reference| (None without both figures or for a zero reference)."""
        if self.reference is None or self.simulated is None or self.reference == 0:
            return None
        return abs(self.simulated - self.reference) / abs(self.reference)

    @property
    def passed(self) -> bool | None:
        """The case's verdict: True, False, or None when it only reports or was skipped."""
        if self.skipped or self.comparison == "report":
            return None
        if self.comparison == "relative":
            return self.relative_error is not None and bool(self.relative_error <= self.tolerance)
        if self.comparison == "greater":
            return bool(self.simulated > self.reference)
        if self.comparison == "less":
            return bool(self.simulated < self.reference)
        return bool(0.0 < self.simulated < self.reference)

    def to_dict(self) -> dict[str, Any]:
        """The case as a row of validation.json."""
        return {"name": self.name, "reference": self.reference, "simulated": self.simulated,
                "relative_error": self.relative_error, "tolerance": self.tolerance, "passed": self.passed,
                "skipped": self.skipped, "comparison": self.comparison, "unit": self.unit,
                "source": self.source, "note": self.note}


def _skip(name: str, source: str, why: str) -> Case:
    return Case(name, None, None, None, source, note=why, skipped=True)


# --------------------------------------------------------------------------- helpers
def _run(document: dict, tmp: Path, name: str):
    import energyopt

    path = tmp / f"{name}.toml"
    path.write_text(tomli_w.dumps(document))
    study = energyopt.load_study(path)
    return study, energyopt.simulate(study)


def _single(robot, joint, q0, moves, **axis):
    return {"robot": {"model": robot},
            "axes": {"X": {"joint": joint, "motor": "msk050b_0600", "drive": "compact_servo_400v",
                           "initial_position_rad": q0, **axis}},
            "simulation": {"start_delay_s": 0.05}, "moves": moves}


LOSSLESS_MOTOR = {"coulomb_friction_nm": 0.0, "viscous_friction_nm_s_per_rad": 0.0,
                  "iron_hysteresis_coefficient_nm": 0.0, "iron_eddy_coefficient_nm_s_per_rad": 0.0}
LOSSLESS_INVERTER = {"igbt_threshold_voltage_v": 0.0, "igbt_slope_resistance_ohm": 0.0,
                     "diode_threshold_voltage_v": 0.0, "diode_slope_resistance_ohm": 0.0,
                     "switching_energy_j": 0.0, "recovery_energy_j": 0.0, "standby_power_w": 0.0}
IDEAL_GEAR = {"efficiency_forward": 1.0, "efficiency_backward": 1.0}


# --------------------------------------------------------------------------- closed form
def closed_form_cases(tmp: Path) -> list[Case]:
    """The cases held against closed-form physics (flywheel, pendulum, ...), their studies in ``tmp``."""
    cases = []
    # flywheel: disc 20 kg, r 0.2 m -> 0.4 kg m^2 (robots/flywheel/robot.urdf); gear 10
    distance, v, a, j = 20.0, 10.0, 40.0, 400.0
    doc = _single("flywheel", "shaft", 0.0, [{"targets_rad": {"X": distance}, "dwell_s": 0.3}],
                  max_velocity_rad_s=v, max_acceleration_rad_s2=a, max_jerk_rad_s3=j,
                  motor_overrides=LOSSLESS_MOTOR, gearbox_overrides=IDEAL_GEAR, inverter_overrides=LOSSLESS_INVERTER)
    study, result = _run(doc, tmp, "flywheel")
    motor = study.axes[0].drivetrain.motor
    N = study.axes[0].drivetrain.gearbox.gear_ratio
    inertia_joint = 0.4 + motor.rotor_inertia_kg_m2 * N ** 2
    t_j, t_a = a / j, v / a - a / j
    integral_a2 = 2.0 * a * a * (2.0 * t_j / 3.0 + t_a)          # ∫a² of the 7-segment profile
    copper = 3.0 * motor.phase_resistance_ohm * (inertia_joint / (N * motor.torque_constant_nm_per_a)) ** 2 * integral_a2
    s = result.summary()["axes"]["X"]
    src = "closed form: i = J a N / (N^2 K_T) on a 7-segment jerk-limited profile, ∫a² = 2a²(2T_j/3 + T_a)"
    cases.append(Case("closed_form_flywheel_copper_loss", copper, s["copper_loss_j"], 0.01, src, unit="J"))
    cases.append(Case("closed_form_flywheel_net_energy", copper, s["energy_j"], 0.01,
                      "closed form: a lossless drive train returns the kinetic energy, net = copper loss", unit="J"))
    peak_mech = float(np.max(result.energies["mechanical_energy_j"][:, 0]))
    cases.append(Case("closed_form_flywheel_kinetic_energy", 0.5 * inertia_joint * v * v, peak_mech, 0.01,
                      "closed form: ½ (J_disc + J_rotor N²) v_max²", unit="J"))
    # pendulum: 10 kg bob at 0.5 m (robots/pendulum/robot.urdf), gear 50
    theta1, theta2 = 0.0, 1.2
    doc = _single("pendulum", "hinge", theta1, [{"targets_rad": {"X": theta2}, "dwell_s": 1.0}],
                  max_velocity_rad_s=2.0, max_acceleration_rad_s2=8.0, max_jerk_rad_s3=80.0)
    study, result = _run(doc, tmp, "pendulum")
    s = result.summary()["axes"]["X"]
    lift = 10.0 * G * 0.5 * (math.cos(theta1) - math.cos(result.position[-1, 0]))
    losses = sum(s[k] for k in ("copper_loss_j", "iron_loss_j", "friction_loss_j", "gear_loss_j", "inverter_loss_j",
                                "magnetic_energy_change_j"))
    cases.append(Case("closed_form_pendulum_lift", lift, s["energy_j"] - losses, 0.01,
                      "closed form: net energy - losses = m g Δh, m = 10 kg, l = 0.5 m", unit="J"))
    holding = 10.0 * G * 0.5 * math.sin(result.position[-1, 0]) / study.axes[0].drivetrain.gearbox.gear_ratio
    cases.append(Case("closed_form_pendulum_holding_torque", holding, abs(float(result.torque_nm[-1, 0])), 0.005,
                      "closed form: motor torque = m g l sin θ / N at standstill", unit="N m"))
    # capacitor: flywheel braking into a diode-fed DC link with nothing else drawing
    doc = _single("flywheel", "shaft", 0.0, [{"targets_rad": {"X": 60.0}, "dwell_s": 0.3}],
                  max_velocity_rad_s=18.0, max_acceleration_rad_s2=60.0, max_jerk_rad_s3=600.0,
                  motor_overrides=LOSSLESS_MOTOR, gearbox_overrides={"gear_ratio": 20.0},
                  inverter_overrides={"standby_power_w": 0.0})
    doc["bus"] = {"supply": "diode_rectifier_400v", "supply_overrides": {"standby_power_w": 0.0}}
    study, result = _run(doc, tmp, "capacitor")
    bus = result.bus_series[0]
    blocked = np.nonzero((bus.voltage_v > 540.0) & (np.abs(bus.supply_current_a) < 1e-12))[0]
    run_end = np.nonzero(np.diff(blocked) != 1)[0]
    k1 = blocked[0]
    k2 = blocked[run_end[0]] if run_end.size else blocked[-1]
    returned = -(result.energy_j[k2, 0] - result.energy_j[k1, 0])
    stored = 0.5 * bus.capacitance_f * (bus.voltage_v[k2] ** 2 - bus.voltage_v[k1] ** 2)
    cases.append(Case("closed_form_capacitor_charging", stored, returned, 0.01,
                      "closed form: braking energy into a blocked diode link = ½ C (U₂² − U₁²)", unit="J"))
    return cases


# --------------------------------------------------------------------------- mujoco
def _mujoco_model(study):
    import mujoco

    path = resolve(study.document["robot"]["model"], "robot", Path(study.path).parent)
    spec = mujoco.MjSpec.from_file(str(path))
    payload = study.document["robot"].get("payload")
    if payload:
        parent = spec.body(payload["frame"])
        if parent is None:
            raise ValueError(f"MuJoCo model has no body {payload['frame']!r} for the payload")
        body = parent.add_body()
        body.name = "energyopt_payload"
        body.mass = float(payload["mass_kg"])
        body.ipos = list(payload.get("center_of_mass_m", [0.0, 0.0, 0.0]))
        body.inertia = [max(float(x), 1e-12) for x in payload.get("inertia_kg_m2", [0.0, 0.0, 0.0])]
        body.explicitinertial = True
    model = spec.compile()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT   # inside the limits: no contact, no limit force
    for axis in study.axes:
        model.dof_armature[model.joint(axis.joint).dofadr[0]] = \
            axis.drivetrain.reflected_inertia_kg_m2
    return model


def mujoco_cases(tmp: Path) -> list[Case]:
    """The cases held against MuJoCo's inverse dynamics of the same robots (skipped without mujoco)."""
    try:
        import mujoco
    except ImportError:
        return [_skip("mujoco_inverse_dynamics", "MuJoCo", "the mujoco package is not installed "
                      "(pip install 'energyopt[validation]')")]
    import energyopt
    from .sim.fast import FastEvaluator

    cases = []
    for label, path in (("pick_and_place", studies_dir() / "pick_and_place" / "study.toml"),
                        ("kr10_swing", studies_dir() / "validation" / "kr10_swing.toml")):
        study = energyopt.load_study(path)
        result = energyopt.simulate(study)
        dt = study.simulation.step_s
        q, v = result.position, result.velocity
        a = np.gradient(v, dt, axis=0)
        ours = FastEvaluator(study).inverse_dynamics(q, v, a)      # energyopt's compiled dynamics
        model = _mujoco_model(study)
        data = mujoco.MjData(model)
        locked = study.document["robot"].get("locked_configuration", {})
        theirs = np.empty_like(ours)
        qadr = {model.joint(i).name: (model.jnt_qposadr[i], model.jnt_dofadr[i]) for i in range(model.njnt)}
        for name, value in locked.items():
            data.qpos[qadr[name][0]] = value
        idx = [qadr[axis.joint] for axis in study.axes]
        for k in range(len(q)):
            for m, (qa, da) in enumerate(idx):
                data.qpos[qa] = q[k, m]
                data.qvel[da] = v[k, m]
                data.qacc[da] = a[k, m]
            mujoco.mj_inverse(model, data)
            theirs[k] = [data.qfrc_inverse[da] for _, da in idx]
        src = f"MuJoCo {mujoco.__version__} mj_inverse on the same URDF (payload added with MjSpec, armature J_r N²)"
        for m, axis in enumerate(study.axes):
            error = float(np.linalg.norm(ours[:, m] - theirs[:, m]))
            scale = float(np.linalg.norm(theirs[:, m]))
            cases.append(Case(f"mujoco_{label}_torque_{axis.name}", scale, scale + error, 0.005, src,
                              unit="N m (rms norm)",
                              note="reference = ‖τ_MuJoCo‖, simulated = ‖τ_MuJoCo‖ + ‖τ_energyopt − τ_MuJoCo‖ "
                                   "over the trajectory, so the relative error is the relative rms difference"))
        work_ours = float(np.sum(np.clip(ours * v, 0, None)) * dt)
        work_theirs = float(np.sum(np.clip(theirs * v, 0, None)) * dt)
        cases.append(Case(f"mujoco_{label}_mechanical_energy", work_theirs, work_ours, 0.005, src, unit="J",
                          note="positive mechanical work Σ∫max(τ q̇, 0) dt of the actuated joints"))
    return cases


# --------------------------------------------------------------------------- voraus
def default_measured_path() -> Path:
    """Where the voraus-AD sample is looked for (../shared/validation/voraus-ad/test.parquet)."""
    for base in (Path.cwd(), REPO):
        candidate = (base / ".." / "shared" / "validation" / "voraus-ad" / "test.parquet").resolve()
        if candidate.is_file():
            return candidate
    return (REPO / ".." / "shared" / "validation" / "voraus-ad" / "test.parquet").resolve()


#: columns the voraus-AD loss identification reads
VORAUS_COLUMNS = ("sample", "time", "robot_voltage", "robot_current") + tuple(
    f"{name}_{j}" for j in range(1, 7) for name in ("motor_iq", "motor_id", "power_motor_el", "power_motor_mech",
                                                     "motor_velocity"))


def _voraus_cycles(path: Path):
    """The measured cycles of a voraus-AD parquet file; any file that is not one is an :class:`InputError`
    naming ``--measured`` and what is wrong (unreadable, a column missing or not numeric, too few cycles)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path, columns=None)
    except Exception as exc:   # pyarrow raises ArrowInvalid / ArrowIOError / OSError for files that are not parquet
        reason = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
        raise InputError("measured", str(path), f"not a readable parquet file ({reason})") from None
    missing = [c for c in VORAUS_COLUMNS if c not in table.column_names]
    if missing:
        raise InputError("measured", str(path), f"column {missing[0]!r} is missing ({len(missing)} of the "
                         f"{len(VORAUS_COLUMNS)} voraus-AD columns are); allowed: a voraus-AD file")
    data = {}
    for c in VORAUS_COLUMNS:
        try:
            column = np.asarray(table.column(c).to_numpy(zero_copy_only=False), dtype=float)
        except (TypeError, ValueError, Exception):   # strings, nested or null-only columns
            raise InputError("measured", f"{path}: {c}", "is not a numeric column") from None
        if column.ndim != 1 or not np.all(np.isfinite(column)):
            raise InputError("measured", f"{path}: {c}", "holds missing or non-finite values; allowed: finite numbers")
        data[c] = column
    if len(np.unique(data["sample"])) < 3:
        raise InputError("measured", str(path), f"has {len(np.unique(data['sample']))} cycles (column 'sample'); "
                         "allowed: at least 3 (two to identify the losses, one or more to predict)")
    cycles = {}
    for sample in np.unique(data["sample"]):
        m = data["sample"] == sample
        t = data["time"][m]
        if t.size < 2 or not np.all(np.diff(t) > 0):
            raise InputError("measured", f"{path}: time", f"cycle {sample:g} has no increasing time column; "
                             "allowed: at least two samples per cycle, time strictly increasing")
        cyc = {"t": t, "dc_power": data["robot_voltage"][m] * data["robot_current"][m], "axes": []}
        for j in range(1, 7):
            iq, id_ = data[f"motor_iq_{j}"][m], data[f"motor_id_{j}"][m]
            cyc["axes"].append({"el": data[f"power_motor_el_{j}"][m], "mech": data[f"power_motor_mech_{j}"][m],
                                "i": np.sqrt(iq ** 2 + id_ ** 2), "w": data[f"motor_velocity_{j}"][m]})
        cycles[int(sample)] = cyc
    return cycles


def check_measured(path: Path) -> None:
    """Read a ``--measured`` file up front, so a bad one fails before the other cases run."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return                               # the case is skipped with its own note
    _voraus_cycles(Path(path))


def _integrate(t, p):
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))


def _voraus_fit(cycles: dict, train: list) -> tuple[list, list, np.ndarray]:
    """The loss chain fitted on the ``train`` cycles: per motor P_el - P_mech = R_eq i² + k_h |w| + k_e w² (copper
    + iron/drag, energyopt's structure) and the user model's R alone; the inverter and standby
    P_dc - Σ P_el = Σ (V0 |i| + r i²) + P_standby (conduction/switching ∝ |i|, i²)."""
    from .identify.losses import nonnegative_fit

    motor_fit, user_fit = [], []
    for j in range(6):
        X = np.vstack([np.column_stack([c["axes"][j]["i"] ** 2, np.abs(c["axes"][j]["w"]), c["axes"][j]["w"] ** 2])
                       for c in (cycles[k] for k in train)])
        y = np.concatenate([cycles[k]["axes"][j]["el"] - cycles[k]["axes"][j]["mech"] for k in train])
        motor_fit.append(nonnegative_fit(X, y, ("R_eq", "k_h", "k_e")).values)
        user_fit.append(nonnegative_fit(X[:, :1], y, ("R",)).values)   # the generic user model: mechanical + I²R only
    X = np.vstack([np.column_stack([sum(ax["i"] for ax in c["axes"]), sum(ax["i"] ** 2 for ax in c["axes"]),
                                    np.ones_like(c["t"])]) for c in (cycles[k] for k in train)])
    y = np.concatenate([c["dc_power"] - sum(ax["el"] for ax in c["axes"]) for c in (cycles[k] for k in train)])
    return motor_fit, user_fit, nonnegative_fit(X, y, ("V0", "r", "standby")).values


def voraus_cases(measured: Path | None) -> list[Case]:
    """The loss chain of a real robot identified on two of its cycles, its electrical and DC energy predicted on
    the others, with the non-negative fit of ``energyopt identify --what losses`` (identify.losses): the sample
    has no URDF, so the chain is fitted on its own measured powers rather than through a study's twin."""
    path = Path(measured) if measured else default_measured_path()
    source = f"voraus-AD sample ({path.name}): measured DC input and per-axis electrical power of a 6-axis robot"
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return [_skip("voraus_measured_energy", source, "pyarrow is not installed (pip install 'energyopt[validation]')")]
    if not path.is_file():
        return [_skip("voraus_measured_energy", source, f"measured data not found at {path} (--measured PATH)")]
    cycles = _voraus_cycles(path)
    ids = sorted(cycles)
    train, test = ids[:2], ids[2:]
    motor_fit, user_fit, inverter = _voraus_fit(cycles, train)
    cases = []
    note = (f"identified on cycles {train}; motor R_eq [Ω-equiv.] = "
            + ", ".join(f"{f[0]:.2f}" for f in motor_fit)
            + f"; inverter V0 = {inverter[0]:.3f} V, r = {inverter[1]:.3f} Ω, standby = {inverter[2]:.1f} W")
    dc_errors = {"drive": [], "user": []}
    for k in test:
        c = cycles[k]
        predicted_el = []
        for j, ax in enumerate(c["axes"]):
            f = motor_fit[j]
            p = ax["mech"] + f[0] * ax["i"] ** 2 + f[1] * np.abs(ax["w"]) + f[2] * ax["w"] ** 2
            predicted_el.append(p)
            measured_e = _integrate(c["t"], ax["el"])
            loss_e = measured_e - _integrate(c["t"], ax["mech"])
            # an axis whose loss is below 1 J per cycle (wrist axes 5 and 6) is reported without a verdict:
            # two 1 s cycles at 100 Hz cannot identify a loss that small (a 0.3 J miss is 13 % on axis 6)
            judged = loss_e >= 1.0
            cases.append(Case(f"voraus_cycle{k}_axis{j + 1}_electrical_energy", measured_e, _integrate(c["t"], p),
                              0.05 if judged else None, source, comparison="relative" if judged else "report",
                              unit="J", note=note if judged else f"loss {loss_e:.2f} J < 1 J per cycle: reported, "
                              "not judged; " + note))
        total_i = sum(ax["i"] for ax in c["axes"])
        total_i2 = sum(ax["i"] ** 2 for ax in c["axes"])
        p_dc = sum(predicted_el) + inverter[0] * total_i + inverter[1] * total_i2 + inverter[2]
        measured_dc = _integrate(c["t"], c["dc_power"])
        if not measured_dc > 0:
            raise InputError("measured", f"{path}: robot_voltage, robot_current", f"cycle {k} draws "
                             f"{measured_dc:.4g} J from the DC input; allowed: a cycle that draws energy")
        predicted_dc = _integrate(c["t"], p_dc)
        cases.append(Case(f"voraus_cycle{k}_dc_input_energy", measured_dc, predicted_dc, 0.05, source, unit="J",
                          note=note))
        user_dc = _integrate(c["t"], sum(ax["mech"] + user_fit[j][0] * ax["i"] ** 2 for j, ax in enumerate(c["axes"])))
        dc_errors["drive"].append(abs(predicted_dc - measured_dc) / measured_dc)
        dc_errors["user"].append(abs(user_dc - measured_dc) / measured_dc)
    cases.append(Case("voraus_user_model_dc_error_exceeds_drive_model", float(np.mean(dc_errors["drive"])),
                      float(np.mean(dc_errors["user"])), None, source, comparison="greater", unit="relative error",
                      note="mean relative DC-input energy error on the held-out cycles: drive model (reference) vs "
                           "the generic user model (mechanical + I²R, simulated)"))
    return cases


# --------------------------------------------------------------------------- seed findings
def seed_cases(tmp: Path) -> list[Case]:
    """The cases of the seed paper's findings, checked on the reference study."""
    import energyopt

    study = energyopt.load_study(studies_dir() / "pick_and_place" / "study.toml")
    result = energyopt.simulate(study)
    t = result.time_s
    k0, k1 = np.searchsorted(t, result.move_starts_s[0]), np.searchsorted(t, result.move_ends_s[0])
    k2, k3 = np.searchsorted(t, result.move_starts_s[1]), np.searchsorted(t, result.move_ends_s[1])
    src = "seed paper's findings on the KR10 pick-and-place cycle; simulated: the reference study"
    up = float(np.sum(result.energy_j[k1] - result.energy_j[k0]))
    cases = [Case("seed_energy_rises_during_upward_motion", 0.0, up, None, src, comparison="greater", unit="J",
                  note="net DC energy of both axes during the upward move")]
    recovered = float(np.sum(result.energies["recovered_energy_j"][-1]))
    consumed = float(np.sum(result.energies["consumed_energy_j"][-1]))
    cases.append(Case("seed_part_of_braking_energy_recovered", consumed, recovered, None, src, comparison="between",
                      unit="J", note="0 < recovered < consumed"))
    mech = study.mechanics
    released = float(mech.potential_energy(result.position[k2])[0] - mech.potential_energy(result.position[k3])[0])
    returned = float(np.sum(result.energies["recovered_energy_j"][k3] - result.energies["recovered_energy_j"][k2]))
    cases.append(Case("seed_downward_motion_returns_potential_energy", released, returned, None, src,
                      comparison="between", unit="J",
                      note="energy returned to the DC link during the downward move, below the potential energy "
                           "released (pinocchio) because of the losses"))

    def gap(summary):
        net = sum(a["energy_j"] for a in summary["axes"].values())
        user = sum(a["user_model_energy_j"] for a in summary["axes"].values())
        return (net - user) / net

    def lift(v, name):
        doc = _single("pendulum", "hinge", -0.4, [{"targets_rad": {"X": 1.2}, "dwell_s": 0.02}],
                      max_velocity_rad_s=v, max_acceleration_rad_s2=40.0, max_jerk_rad_s3=800.0,
                      gearbox_overrides={"gear_ratio": 40.0})
        doc["robot"]["payload"] = {"frame": "tip", "mass_kg": 20.0}
        return gap(_run(doc, tmp, name)[1].summary())
    fast, slow = lift(10.0, "seed_fast"), lift(0.3, "seed_slow")
    why = ("the gap is the inverter loss (conduction + switching + standby), which the user model ω·τ + I²R leaves "
           "out; its size depends on the power stage's data, unknown for the seed's drives (ours: [U] estimates at "
           "8 kHz), so it is published, not judged")
    cases.append(Case("seed_user_model_gap_reference_study", None, gap(result.summary()), None, src,
                      comparison="report", unit="share of net energy", note=why))
    cases.append(Case("seed_user_model_gap_fast_heavy_lift", None, fast, None,
                      src + " (pendulum + 20 kg lifted at 10 rad/s, 400 rad/s at the motor)", comparison="report",
                      unit="share of net energy", note=why))
    cases.append(Case("seed_user_model_gap_grows_at_high_torque_low_speed", fast, slow, None,
                      src + " (the same lift at 0.3 rad/s vs 10 rad/s)", comparison="greater",
                      unit="share of net energy", note="gap of the slow lift (simulated) vs the fast lift (reference)"))
    return cases


def run_validation(measured: Path | None = None, progress: Callable[[str], None] | None = None) -> list[Case]:
    """Every validation case, in the order closed form, MuJoCo, measured data, seed."""
    cases: list[Case] = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        for label, group in (("closed form", lambda: closed_form_cases(tmp_path)),
                             ("MuJoCo", lambda: mujoco_cases(tmp_path)),
                             ("measured data", lambda: voraus_cases(measured)),
                             ("seed findings", lambda: seed_cases(tmp_path))):
            if progress:
                progress(label)
            cases.extend(group())
    return cases


def format_table(cases: list[Case]) -> str:
    """The cases as the table ``energyopt validate`` prints."""
    rows = [f"{'case':<58}{'reference':>14}{'simulated':>14}{'rel. error':>12}{'tolerance':>11}  result"]
    for c in cases:
        ref = "—" if c.reference is None else f"{c.reference:.5g}"
        sim = "—" if c.simulated is None else f"{c.simulated:.5g}"
        err = "—" if c.relative_error is None or c.comparison != "relative" else f"{100 * c.relative_error:.3f} %"
        tol = {"relative": f"{100 * c.tolerance:.2f} %" if c.tolerance else "—", "greater": "sim > ref",
               "less": "sim < ref", "between": "0<sim<ref", "report": "—"}[c.comparison]
        status = "skipped" if c.skipped else ("reported" if c.comparison == "report" else
                                              ("pass" if c.passed else "FAIL"))
        rows.append(f"{c.name:<58}{ref:>14}{sim:>14}{err:>12}{tol:>11}  {status}")
        if c.skipped:
            rows.append(f"    ({c.note})")
    return "\n".join(rows)
