"""Shared DC bus: energy books, capacitor physics, supplies, chopper, sharing, coupling back to the drives."""

from __future__ import annotations

import numpy as np
import pytest

import energyopt
from conftest import LOSSLESS_MOTOR, REPO, single_axis_document, write_study
from energyopt.cli import main

SHARING = REPO / "studies" / "dc_bus_sharing"


@pytest.fixture(scope="module")
def sharing_results():
    return {name: energyopt.simulate(energyopt.load_study(SHARING / f"{name}.toml"))
            for name in ("study", "separate", "regenerative")}


def _buses(summary):
    return summary["buses"]


def test_books_close(reference_result, sharing_results):
    results = [reference_result[1], *sharing_results.values()]
    for result in results:
        summary = result.summary()
        for bus in _buses(summary).values():
            drives = sum(summary["axes"][a]["energy_j"] for a in bus["axes"])
            lhs = bus["grid_import_energy_j"] - bus["grid_export_energy_j"]
            rhs = (drives + bus["chopper_energy_j"] + bus["capacitor_energy_change_j"] + bus["supply_loss_j"]
                   + bus["standby_energy_j"])
            assert abs(lhs - rhs) <= 1e-6 * bus["grid_import_energy_j"]
            assert bus["supply_loss_j"] >= 0 and bus["chopper_energy_j"] >= 0


def test_chopper_actually_works_in_the_separate_case(sharing_results):
    table_bus = sharing_results["separate"].summary()["buses"]["T"]
    assert table_bus["chopper_energy_j"] > 10.0
    assert table_bus["max_voltage_v"] <= 820.0 + 5.0     # hysteresis holds the link near the on threshold


def _flywheel_brake_doc(**bus):
    doc = single_axis_document("flywheel", "shaft", 0.0, [{"targets_rad": {"X": 60.0}, "dwell_s": 0.3}],
                               max_velocity_rad_s=18.0, max_acceleration_rad_s2=60.0, max_jerk_rad_s3=600.0,
                               motor_overrides=LOSSLESS_MOTOR, gearbox_overrides={"gear_ratio": 20.0},
                               inverter_overrides={"standby_power_w": 0.0})
    doc["bus"] = {"supply": "diode_rectifier_400v", "supply_overrides": {"standby_power_w": 0.0}, **bus}
    return doc


def test_regenerated_energy_charges_the_capacitor(tmp_path):
    """While the diode blocks and the chopper is off, all braking energy goes into ½ C (U2² − U1²)."""
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, _flywheel_brake_doc())))
    bus = result.bus_series[0]
    blocked = np.nonzero((bus.voltage_v > 540.0) & (np.abs(bus.supply_current_a) < 1e-12))[0]
    assert blocked.size > 100
    k1, k2 = blocked[0], blocked[-1]
    assert np.all(np.diff(blocked[:50]) == 1)
    k2 = blocked[np.nonzero(np.diff(blocked) != 1)[0][0]] if np.any(np.diff(blocked) != 1) else k2
    returned = -(result.energy_j[k2, 0] - result.energy_j[k1, 0])
    u1, u2 = bus.voltage_v[k1], bus.voltage_v[k2]
    stored = 0.5 * bus.capacitance_f * (u2 ** 2 - u1 ** 2)
    assert returned > 1.0
    assert stored == pytest.approx(returned, rel=1e-6)
    assert bus.max_voltage_v < 820.0 and result.summary()["buses"]["bus"]["chopper_energy_j"] == 0.0


def test_chopper_holds_the_threshold(tmp_path):
    doc = _flywheel_brake_doc(chopper="brake_chopper_33ohm", chopper_overrides={"on_voltage_v": 600.0,
                                                                              "off_voltage_v": 580.0})
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc)))
    summary = result.summary()["buses"]["bus"]
    assert summary["chopper_energy_j"] > 1.0
    # the link can overshoot the on threshold only within one controller cycle's charge
    assert summary["max_voltage_v"] < 605.0
    bus = result.bus_series[0]
    on = bus.chopper_power_w > 0
    assert np.all(bus.voltage_v[on] > 570.0)


def test_diode_supply_never_exports(reference_result, sharing_results):
    for result in [reference_result[1], sharing_results["study"], sharing_results["separate"]]:
        for bus in result.bus_series:
            assert bus.supply == "diode"
            assert np.all(bus.supply_current_a >= 0.0)
            assert np.all(bus.supply_power_w >= -1e-9)
        for summary in _buses(result.summary()).values():
            assert summary["grid_export_energy_j"] == 0.0


def test_regenerative_supply_burns_nothing_in_the_chopper(sharing_results):
    summary = sharing_results["regenerative"].summary()["buses"]["bus"]
    assert summary["supply"] == "regenerative"
    assert summary["chopper_energy_j"] == 0.0
    assert summary["grid_export_energy_j"] > 10.0
    assert summary["max_voltage_v"] < 760.0


def test_shared_bus_never_needs_more_grid_energy(tmp_path):
    """The shared link is the separate links in parallel (same total C, standby, source conductance):
    sharing can only add routes for braking energy."""
    base = energyopt.load_study(SHARING / "study.toml").document
    per_axis_supply = {"standby_power_w": 5.0, "source_resistance_ohm": 0.9}
    separate = dict(base)
    separate.pop("bus")
    separate["buses"] = {a: {"axes": [a], "supply": "compact_converter_400v", "supply_overrides": per_axis_supply,
                             "chopper": "brake_chopper_100ohm"} for a in ("A2", "A3", "T")}
    shared = dict(base)
    shared["bus"] = {"axes": ["A2", "A3", "T"], "supply": "compact_converter_400v",
                     "supply_overrides": {"standby_power_w": 15.0, "source_resistance_ohm": 0.3,
                                          "dc_link_capacitance_f": 3 * 150e-6},
                     "chopper": "brake_chopper_100ohm"}
    grid = {}
    for name, doc in (("separate", separate), ("shared", shared)):
        doc = {k: v for k, v in doc.items()}
        doc["robot"] = dict(doc["robot"], model="kr10_cell")
        s = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc, f"{name}.toml"))).summary()
        buses = _buses(s)
        grid[name] = sum(b["grid_import_energy_j"] - b["grid_export_energy_j"] - b["capacitor_energy_change_j"]
                         for b in buses.values())
        assert sum(b["capacitance_f"] for b in buses.values()) == pytest.approx(3 * 150e-6 + 3 * 110e-6)
    assert grid["shared"] <= grid["separate"]


def test_torque_at_speed_drops_when_the_bus_sags(tmp_path):
    def run(resistance):
        doc = single_axis_document("flywheel", "shaft", 0.0, [{"targets_rad": {"X": 40.0}, "dwell_s": 0.05}],
                                   max_velocity_rad_s=19.0, max_acceleration_rad_s2=400.0, max_jerk_rad_s3=40000.0,
                                   gearbox_overrides={"gear_ratio": 30.0},
                                   controller_overrides={"following_error_limit_rad": 100.0})
        doc["bus"] = {"supply": "diode_rectifier_400v",
                      "supply_overrides": {"source_resistance_ohm": resistance, "undervoltage_v": 150.0}}
        return energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc, f"r{resistance}.toml")))
    stiff, weak = run(0.3), run(20.0)
    assert weak.bus_series[0].min_voltage_v < stiff.bus_series[0].min_voltage_v - 100.0
    # motor torque when passing 16 rad/s (480 rad/s at the motor) on the way up: the stiff link still
    # gives the full 9 N m, the sagging one cannot drive the current against back-EMF and p w L i
    def torque_at(result, speed):
        k = np.argmax(result.velocity[:, 0] > speed)
        return result.torque_nm[k, 0]
    assert torque_at(stiff, 16.0) == pytest.approx(9.0, rel=1e-3)
    assert torque_at(weak, 16.0) < 0.8 * torque_at(stiff, 16.0)


BAD_BUS = {
    "on_no_bus": ({"buses": {"b1": {"axes": ["A2"], "supply": "diode_rectifier_400v"}}}, "on no bus"),
    "on_two_buses": ({"buses": {"b1": {"axes": ["A2", "A3"], "supply": "diode_rectifier_400v"},
                                "b2": {"axes": ["A3"], "supply": "diode_rectifier_400v"}}}, "already on bus"),
    "threshold_below_nominal": ({"bus": {"supply": "diode_rectifier_400v", "chopper": "brake_chopper_33ohm",
                                         "chopper_overrides": {"on_voltage_v": 530.0, "off_voltage_v": 500.0}}},
                                "above the nominal DC voltage"),
    "non_positive_capacitance": ({"bus": {"supply": "diode_rectifier_400v",
                                          "supply_overrides": {"dc_link_capacitance_f": 0.0}}},
                                 "dc_link_capacitance_f"),
    "unknown_supply_field": ({"bus": {"supply": "diode_rectifier_400v", "supply_overrides": {"voltage_v": 600.0}}},
                             "not a parameter of a diode supply"),
}


@pytest.mark.parametrize("case", sorted(BAD_BUS))
def test_bad_bus_input(tmp_path, capsys, case):
    change, phrase = BAD_BUS[case]
    doc = dict(energyopt.load_study(REPO / "studies" / "pick_and_place" / "study.toml").document)
    doc.pop("bus")
    doc.update(change)
    doc["robot"] = dict(doc["robot"], model="kr10_r1100_2")
    path = write_study(tmp_path, doc)
    status = main(["simulate", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and phrase in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_overvoltage_trips_the_drive(tmp_path):
    """Braking into a diode link without a chopper: the link climbs to the overvoltage trip and the drive faults."""
    doc = _flywheel_brake_doc(supply_overrides={"standby_power_w": 0.0, "dc_link_capacitance_f": 1e-4,
                                                 "source_resistance_ohm": 2.0})
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc)))
    faults = result.summary()["faults"]
    assert [f["cause"] for f in faults] == ["overvoltage"]
    k = np.searchsorted(result.time_s, faults[0]["time_s"])
    assert result.bus_series[0].voltage_v[k - 1] > 875.0 - 20.0
    assert result.bus_series[0].max_voltage_v > 875.0


def test_undervoltage_trips_the_drive(tmp_path):
    doc = single_axis_document("flywheel", "shaft", 0.0, [{"targets_rad": {"X": 40.0}, "dwell_s": 0.05}],
                               max_velocity_rad_s=19.0, max_acceleration_rad_s2=400.0, max_jerk_rad_s3=40000.0,
                               gearbox_overrides={"gear_ratio": 30.0},
                               controller_overrides={"following_error_limit_rad": 100.0})
    doc["bus"] = {"supply": "diode_rectifier_400v",
                  "supply_overrides": {"source_resistance_ohm": 20.0, "undervoltage_v": 450.0}}
    result = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc)))
    faults = result.summary()["faults"]
    assert [f["cause"] for f in faults] == ["undervoltage"]
    k = np.searchsorted(result.time_s, faults[0]["time_s"])
    assert result.bus_series[0].voltage_v[k - 1] < 450.0 + 10.0 and result.bus_series[0].min_voltage_v < 450.0
    assert result.drive_state[-1, 0] == 3
