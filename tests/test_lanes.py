"""The lane-parallel step (energyopt.lanes) against casadi: every operation bit for bit, and batched closed-loop
runs equal to one-at-a-time runs to the last bit, with faults, padding lanes and the fallback without a compiler."""

import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import energyopt
from energyopt.sim.compile import compiled
from energyopt.sim.lanes import LANES, KernelFunction
from energyopt.sim.simulate import simulate_batch

REFERENCE = Path(__file__).resolve().parent.parent / "studies" / "pick_and_place" / "study.toml"
SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 1e-300, -1e300, np.inf, -np.inf, np.nan]


def _same(a, b):
    """Equal to the bit, NaN where NaN (array_equal with equal_nan, and the signs of zeros)."""
    return np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a), np.signbit(b))


@pytest.mark.parametrize("lanes", [1, LANES])
def test_every_operation_matches_casadi_bit_for_bit(lanes):
    """Each operation the step uses, and the other casadi operations the kernel writes, on ordinary and
    special values (signed zeros, infinities, NaN): the kernel gives exactly what casadi's own C gives."""
    x, y, c = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("c")
    shared = ca.SX.sym("h")
    expressions = [x + y, x - y, x * y, x / y, -x, x * x, 2 * x, 1 / x, x < y, x <= y, x == y, x != y,
                   ca.logic_and(x, y), ca.logic_or(x, y), ca.logic_not(x), ca.if_else(c, x, y),
                   ca.if_else(x > y, x * shared, 0.0), ca.fmin(x, y), ca.fmax(x, y), ca.sign(x), ca.fabs(x),
                   ca.sqrt(x), ca.tanh(x), ca.sin(x), ca.cos(y), ca.exp(x), ca.log(y), x ** y, x ** 3.5,
                   ca.atan2(x, y), ca.floor(x), ca.ceil(y), ca.mmax(ca.vertcat(x, y, c)), x * shared + y]
    fn = ca.Function("every_op", [x, y, c, shared], [ca.vertcat(*expressions)])
    rng = np.random.default_rng(3)
    grid = np.array([(a, b) for a in SPECIAL for b in SPECIAL])
    values = np.vstack([grid, rng.normal(0, 3, (37, 2))])        # not a whole number of blocks
    cond = rng.choice([0.0, 1.0, -0.0, 2.0], len(values))
    h = np.array([[0.37]])
    out, = KernelFunction(fn, frozenset({3}), lanes)(values[:, :1], values[:, 1:], cond[:, None], h)
    reference = compiled(fn)
    for k, (a, b) in enumerate(values):
        expected = np.asarray(reference(a, b, cond[k], h[0, 0])).ravel()
        assert _same(out[k], expected), (k, a, b, cond[k], np.flatnonzero(~np.isclose(out[k], expected, equal_nan=True)))


@pytest.fixture(scope="module")
def alone(tmp_path_factory):
    """Seven studies of one compiled step (two blocks, the second padded), each run alone on casadi's compiled
    step (what simulate runs without the lane-parallel library): capacitance, limits, move lengths, another
    brake chopper, a drive whose following-error window makes it trip."""
    drive = REFERENCE.parent.parent.parent / "robots" / "drives" / "compact_servo_400v.toml"
    text = drive.read_text()
    assert "following_error_limit_rad = { value = 0.02" in text
    tight = tmp_path_factory.mktemp("drives") / "tight_window.toml"
    tight.write_text(text.replace("following_error_limit_rad = { value = 0.02", "following_error_limit_rad = { value = 0.00001"))
    overrides = [{}, {"bus.extra_capacitance_f": 0.003}, {"axes.A2.max_velocity_rad_s": 1.0},
                 {"moves.1.dwell_s": 0.2, "axes.A3.max_acceleration_rad_s2": 4.0},
                 {"axes.A2.max_jerk_rad_s3": 20.0}, {"bus.chopper": "brake_chopper_100ohm"},
                 {"axes.A3.drive": str(tight)}]
    studies = [energyopt.load_study(REFERENCE, o) for o in overrides]
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys.modules["energyopt.sim.simulate"], "lane_runner", lambda study, lanes=LANES: None)
        return studies, [energyopt.simulate(st) for st in studies]


def _assert_same_run(run, reference):
    assert run.duration_s == reference.duration_s
    for name in ("position", "velocity", "current_a", "torque_nm", "voltage_q_v", "power_w", "energy_j",
                 "drive_state"):
        assert _same(getattr(run, name), getattr(reference, name)), name
    for term, series in reference.energies.items():
        assert _same(run.energies[term], series), term
    for bus, bus_alone in zip(run.bus_series, reference.bus_series):
        assert _same(bus.voltage_v, bus_alone.voltage_v) and _same(bus.supply_current_a, bus_alone.supply_current_a)
    assert run.faults == reference.faults and run.summary() == reference.summary()


@pytest.mark.parametrize("way", ["one-lane single runs", "lane-parallel batch", "casadi map batch"])
def test_runs_equal_casadi_step_runs_to_the_bit(alone, way, monkeypatch):
    """simulate's one-lane step, the batch's four-lane step and the fallback without a C compiler (casadi's map)
    all give the numbers of casadi's compiled step, to the last bit."""
    studies, reference = alone
    if way == "casadi map batch":
        monkeypatch.setattr(sys.modules["energyopt.sim.simulate"], "lane_runner", lambda study, lanes=LANES: None)
    assert len(studies) % LANES != 0
    runs = [energyopt.simulate(st) for st in studies] if way == "one-lane single runs" else simulate_batch(studies)
    for run, single in zip(runs, reference):
        _assert_same_run(run, single)
    assert len({r.duration_s for r in reference}) > 1        # runs of different lengths in one batch
    assert reference[-1].faults and not reference[0].faults  # a drive trips in one of them


def test_periodic_batch_equals_periodic_runs_to_the_bit(monkeypatch):
    """Periodic operation batched cycle by cycle, and run alone on the one-lane step: cycles of different
    lengths, and studies that settle after different numbers of cycles, each give casadi's step's steady cycle
    exactly."""
    overrides = [{"simulation.cycle_time_s": 2.0}, {"simulation.cycle_time_s": 2.3},
                 {"simulation.cycle_time_s": 2.0, "bus.extra_capacitance_f": 0.5},    # settles in one cycle
                 {"simulation.cycle_time_s": 2.1, "axes.A2.max_velocity_rad_s": 1.2},
                 {"simulation.cycle_time_s": 2.0, "bus.chopper": "brake_chopper_100ohm"}]
    studies = [energyopt.load_study(REFERENCE, o) for o in overrides]
    singles = [energyopt.simulate(st) for st in studies]
    batch = simulate_batch(studies)
    monkeypatch.setattr(sys.modules["energyopt.sim.simulate"], "lane_runner", lambda study, lanes=LANES: None)
    reference = [energyopt.simulate(st) for st in studies]
    for together, single, casadi_step in zip(batch, singles, reference):
        assert together.periodic_cycles == single.periodic_cycles == casadi_step.periodic_cycles
        _assert_same_run(together, casadi_step)
        _assert_same_run(single, casadi_step)
    assert len({r.periodic_cycles for r in reference}) > 1 and len({r.duration_s for r in reference}) > 1
