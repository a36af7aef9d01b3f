"""Power-saving modes (issue 33): holding brakes and the 24 V side in the books, the rest modes in the closed loop,
the ``standby`` decision kind and its schedule, checked against hand arithmetic (transition times, coil and
electronics energies), pinocchio's gravity (the brake's static load) and the closed loop's own physics (no current,
no motion while the brake holds)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pinocchio as pin
import pytest

from energyopt import InputError, load_study, optimise, simulate
from energyopt.optimisers.standby import rule_of_thumb, sites
from energyopt.sim.closed_loop import DISABLED, OPERATIONAL
from energyopt.sim.setup import reference_for
from energyopt.sim.standby import precharge_s, transitions_s

# the data files' values (robots/drives/msk050b_0600.toml [brake], compact_servo_400v.toml [control])
COIL_W, ENGAGE_S, RELEASE_S, HOLDING_NM = 12.0, 0.014, 0.030, 5.0
ELECTRONICS_W, OFF_W, ENABLE_S, WAKE_S, EFFICIENCY = 12.0, 3.0, 0.02, 0.25, 0.9
BUS_CYCLE_S = 0.002


@pytest.fixture(scope="module")
def reference():
    return load_study("pick_and_place")


@pytest.fixture(scope="module")
def resting(reference):
    study = reference.with_changes({"standby.axes.A2": ["brake", "brake"], "standby.axes.A3": ["drive_off", "hold"]})
    return study, simulate(study)


def test_brake_coils_enter_the_books_and_nothing_else_moves(reference, reference_result):
    """Without [standby] the DC links' figures are the ones docs quote; the cycle energy gains the two brake coils
    over the whole run from the mains, the electronics are reported beside it."""
    reference_result = reference_result[1]
    s = reference_result.summary()
    control = s["control_supply"]
    duration = reference_result.duration_s
    assert control["brake_coil_energy_j"] == pytest.approx(2 * COIL_W * duration / EFFICIENCY, rel=1e-12)
    assert control["electronics_energy_j"] == pytest.approx(2 * ELECTRONICS_W * duration / EFFICIENCY, rel=1e-12)
    dc = sum(b["grid_import_energy_j"] - b["grid_export_energy_j"] - b["capacitor_energy_change_j"]
             for b in s["buses"].values())
    assert dc == pytest.approx(104.33, abs=0.005)                       # docs/optimise.md's figure, unchanged
    assert reference_result.cycle_energy_j == pytest.approx(dc + control["brake_coil_energy_j"], rel=1e-12)
    assert reference_result.axes["A2"].brake_coil_energy_j == pytest.approx(COIL_W * duration, rel=1e-12)


def test_transition_arithmetic_by_hand(reference):
    """A brake rest needs engage + enable + release and a bus cycle at each end; drive_off also the wake."""
    assert transitions_s(reference, 0, "brake") == pytest.approx(ENGAGE_S + ENABLE_S + RELEASE_S + 2 * BUS_CYCLE_S)
    assert transitions_s(reference, 0, "drive_off") == pytest.approx(
        ENGAGE_S + WAKE_S + ENABLE_S + RELEASE_S + 2 * BUS_CYCLE_S)
    # the 0.3 s dwell is shorter than drive_off's 0.318 s, the 0.4 s one is not
    offered = {(k, d): modes for k, d, modes in sites(reference)}
    assert offered[(0, 0)] == ("hold", "brake", "drive_off") and offered[(0, 1)] == ("hold", "brake")


def test_a_dwell_too_short_never_rests(reference):
    short = reference.with_changes({"moves.0.dwell_s": 0.06, "moves.0.min_dwell_s": 0.06,
                                    "standby.axes.A2": ["brake"]})
    # 0.06 s < 0.014 + 0.02 + 0.03 + 2 x 0.002 = 0.068 s: only hold is offered, and asking for brake holds
    assert all(modes == ("hold",) for k, d, modes in sites(short) if d == 0)
    result = simulate(short)
    first = [r for r in result.control.rests if r.axis == "A2" and r.dwell == 0][0]
    assert first.effective == "hold" and "shorter" in first.note
    assert not np.any(result.drive_state == DISABLED)


def test_the_command_times_by_hand(resting):
    study, result = resting
    for r in result.control.rests:
        if r.effective == "hold":
            continue
        brake_on = math.ceil(r.start_s / BUS_CYCLE_S - 1e-9) * BUS_CYCLE_S
        enable = math.floor((r.end_s - RELEASE_S - ENABLE_S) / BUS_CYCLE_S + 1e-9) * BUS_CYCLE_S
        assert r.brake_on_s == pytest.approx(brake_on) and r.disable_s == pytest.approx(brake_on + ENGAGE_S)
        assert r.enable_s == pytest.approx(enable) and r.brake_off_s == pytest.approx(enable + ENABLE_S)
        assert r.brake_off_s + RELEASE_S <= r.end_s + 1e-12
        wake = enable - WAKE_S if r.effective == "drive_off" else enable
        assert r.wake_s == pytest.approx(wake)


def test_a_resting_axis_in_the_closed_loop(resting):
    """While the brake holds: drive disabled, no current after the winding's decay, no motion, no copper loss;
    after the enable the drive follows again without a fault."""
    study, result = resting
    assert result.ok
    t = result.time_s
    for r in result.control.rests:
        if r.effective == "hold":
            continue
        k = result.axis_names.index(r.axis)
        inside = (t > r.disable_s + 0.04) & (t < r.enable_s - 0.002)     # 10 L/R after the power stage stops
        assert np.all(result.drive_state[inside, k] == DISABLED)
        assert np.max(np.abs(result.current_a[inside, k])) < 1e-3
        assert np.ptp(result.position[inside, k]) < 1e-9 and np.max(np.abs(result.velocity[inside, k])) == 0.0
        copper = result.energies["copper_loss_j"][:, k]
        assert np.interp(r.enable_s - 0.002, t, copper) - np.interp(r.disable_s + 0.04, t, copper) < 1e-6
        after = (t > r.end_s) & (t < r.end_s + 0.2)
        assert np.all(result.drive_state[after, k] == OPERATIONAL)
        assert np.max(np.abs(result.following_error[after, k])) < 0.02


def test_the_24v_books_by_hand(resting):
    study, result = resting
    duration = result.duration_s
    for name in ("A2", "A3"):
        rests = [r for r in result.control.rests if r.axis == name and r.effective != "hold"]
        engaged = sum(r.brake_off_s - r.brake_on_s for r in rests)
        off = sum(r.wake_s - r.disable_s for r in rests if r.effective == "drive_off")
        a = result.axes[name]
        assert a.brake_coil_energy_j == pytest.approx(COIL_W * (duration - engaged), rel=1e-12)
        assert a.control_electronics_energy_j == pytest.approx(ELECTRONICS_W * duration - (ELECTRONICS_W - OFF_W) * off,
                                                               rel=1e-12)
    s = result.summary()
    dc = sum(b["grid_import_energy_j"] - b["grid_export_energy_j"] - b["capacitor_energy_change_j"]
             for b in s["buses"].values())
    coils = sum(result.axes[n].brake_coil_energy_j for n in ("A2", "A3"))
    assert result.cycle_energy_j == pytest.approx(dc + coils / EFFICIENCY, rel=1e-12)


def test_a_brake_that_cannot_hold_is_refused(reference):
    """The brake's static load is gravity through the gear (pinocchio, independently of energyopt's model): a brake
    weaker than it is never offered there, and asking for it is an error naming the field."""
    ref = reference_for(reference)
    mech = reference.mechanics
    sample = int(np.searchsorted(ref.t, reference.simulation.start_delay_s + 0.9))  # in the first dwell
    q = mech.model_coordinates(ref.position[sample])
    gravity = pin.computeGeneralizedGravity(mech.model, mech.model.createData(), q)
    k2 = mech.model.joints[mech.model.getJointId("joint_2")].idx_v
    load_nm = abs(gravity[k2]) / abs(reference.axes[0].drivetrain.gearbox.gear_ratio)
    weak = reference.with_changes({"axes.A2.brake_overrides.holding_torque_nm": 0.5 * load_nm})
    assert all(modes == ("hold",) for k, d, modes in sites(weak) if k == 0)
    assert any(len(modes) > 1 for k, d, modes in sites(weak) if k == 1)
    assert rule_of_thumb(weak).axes["A2"] == ("hold", "hold")
    with pytest.raises(InputError) as err:
        simulate(weak.with_changes({"standby.axes.A2": ["brake"]}))
    assert err.value.field == "standby.axes.A2[0]" and "static load" in err.value.problem
    chosen = optimise(weak, vary="standby")
    assert all(m == "hold" for m in chosen.optimised_study.standby.axes.get("A2", ()))


def test_the_table_is_checked():
    cobot = load_study("ur5_cobot")
    axis = cobot.axis_names[0]
    with pytest.raises(Exception) as err:
        cobot.with_changes({f"standby.axes.{axis}": ["brake"]})
    assert "needs a holding brake" in str(err.value)
    study = load_study("pick_and_place")
    for changes, words in (({"standby.axes.A9": ["brake"]}, "no such axis"),
                           ({"standby.axes.A2": ["nap"]}, "allowed: hold, brake, drive_off"),
                           ({"standby.links.nolink": ["hibernate"]}, "no such DC link")):
        with pytest.raises(Exception) as err:
            study.with_changes(changes)
        assert words in str(err.value)


def test_the_kind_saves_beside_the_rule_and_resimulates(reference, tmp_path):
    result = optimise(reference, vary="standby")
    assert result.savings.energy_percent >= 15.0                       # issue 33's target for the reference
    rule = result.stats["rule_of_thumb"]
    assert result.optimised.cycle_energy_j <= rule["cycle_energy_j"] * (1 + 1e-12)
    assert result.stats["figures"]["optimised"]["electronics_energy_j"] < rule["electronics_energy_j"]
    again = simulate(result.optimised_study)
    assert again.cycle_energy_j == pytest.approx(result.optimised.cycle_energy_j, rel=1e-9)
    files = {p.name for p in result.save(tmp_path, html=False)}
    assert {"standby_schedule.csv", "standby_schedule.json", "report.md"} <= files
    rows = list(csv.DictReader((tmp_path / "standby_schedule.csv").open()))
    assert {(r["axis"], r["dwell"]) for r in rows} == {("A2", "0"), ("A2", "1"), ("A3", "0"), ("A3", "1")}
    for r in rows:
        if r["mode"] != "hold":
            assert float(r["dwell_start_s"]) <= float(r["command_s"]) < float(r["command_end_s"]) <= float(r["dwell_end_s"])
    assert json.loads((tmp_path / "standby_schedule.json").read_text())["units"]["command_s"] == "s"
    assert "Time and energy per axis and phase" in (tmp_path / "report.md").read_text()


def test_hibernation_arithmetic_and_its_verdict(reference):
    """A link's pre-charge after hibernation: t = 0.7 U_mains C (Rexroth's rule, U_mains = U_dc / 1.35); in a dwell
    of tenths of a second a 400 V link never hibernates: C U^2 is hundreds of joules, its standby watts."""
    bus = reference.buses[0]
    u = bus.supply.nominal_voltage_v
    assert precharge_s(bus.capacitance_f, u) == pytest.approx(0.7 * u / 1.35 * bus.capacitance_f)
    assert bus.capacitance_f * u ** 2 > 100.0
    both = reference.with_changes({"standby.axes.A2": ["brake", "brake"], "standby.axes.A3": ["brake", "brake"],
                                   "standby.links.bus": ["hibernate", "hibernate"]})
    result = simulate(both)
    assert result.summary()["control_supply"]["hibernation_energy_j"] == 0.0     # no rest long enough to pre-charge


def test_the_spare_time_split_between_moving_and_resting_by_hand(reference):
    """compose_standby offers the other kind a share of the spare time: the moves' spare dwell and a cell
    sequence's slack in the cycle shrink to that share, the rest kept in the dwells (the motion unchanged)."""
    from energyopt.optimisers.compose_standby import spare_share_study
    from energyopt.optimisers.sequence import rigid_schedule
    variant = spare_share_study(reference, 0.25)
    for old, new in zip(reference.moves, variant.moves):
        assert new.dwell_s == old.dwell_s
        assert new.dwell_s - new.min_dwell_s == pytest.approx(0.25 * (old.dwell_s - old.min_dwell_s))
    cell = load_study("cell_sequencing")

    def slacks(study):
        starts, ends = rigid_schedule(study)
        return [study.simulation.cycle_time_s - (ends[s.moves[-1]] + study.moves[s.moves[-1]].dwell_s
                                                 - starts[s.moves[0]]) for s in study.sequences]
    halved = spare_share_study(cell, 0.5)
    assert slacks(halved) == pytest.approx([0.5 * s for s in slacks(cell)])
    assert np.allclose(simulate(halved).position, simulate(cell).position, atol=1e-12)
