"""Cyclic synchronous position: setpoint streams, the drive's fine interpolation, the closed loop on them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import energyopt
from conftest import pendulum_document, write_study
from energyopt.cli import main
from energyopt.motion.interpolator import interpolate
from energyopt.motion.setpoints import Stream

BUS = 0.002


def _write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    names = list(columns)
    rows = ["time_s," + ",".join(names)]
    length = len(next(iter(columns.values())))
    for k in range(length):
        rows.append(f"{k * BUS!r}," + ",".join(repr(float(columns[n][k])) for n in names))
    path.write_text("\n".join(rows) + "\n")
    return path


def _ruckig_stream(tmp_path: Path, target: float) -> Path:
    """The positioning move 0 -> target of the pendulum study, as the command side would stream it."""
    study = energyopt.load_study(write_study(tmp_path, pendulum_document(), "positioning.toml"))
    (_, motion), = interpolate(study.axis_names, np.zeros(1), [study.moves[0]])
    samples = int(np.ceil(motion.duration / BUS)) + 1
    position, _, _ = motion.sample(0, np.arange(samples) * BUS)
    return _write_csv(tmp_path / "stream.csv", {"P": position}), study


def _balance(study, result):
    mech = study.mechanics
    q, v = result.position, result.velocity
    delta = (mech.kinetic_energy(q[-1], v[-1])[0] + mech.potential_energy(q[-1])[0]
             - mech.kinetic_energy(q[0], v[0])[0] - mech.potential_energy(q[0])[0])
    s = result.summary()["axes"]["P"]
    return abs(s["mechanical_energy_j"] - delta) / s["consumed_energy_j"]


# cubic: position, velocity and acceleration feed-forward from the interpolant, as the positioning move has;
# linear: no acceleration feed-forward, so the velocity loop works harder (more current, more loss)
CLOSENESS = {"cubic": (0.002, 0.005, 1e-4), "linear": (0.02, 0.03, 5e-4)}


@pytest.mark.parametrize("interpolation", ["cubic", "linear"])
def test_closed_loop_follows_a_stream_like_the_same_positioning_move(tmp_path, interpolation):
    csv_path, positioning = _ruckig_stream(tmp_path, 0.5)
    doc = pendulum_document("pendulum_csp")
    doc["moves"][0] = {"setpoints": csv_path.name, "interpolation": interpolation, "dwell_s": 0.2}
    csp = energyopt.load_study(write_study(tmp_path, doc, "csp.toml"))
    assert csp.moves[0].stream is not None and csp.moves[0].targets["P"] == pytest.approx(0.5)
    a, b = energyopt.simulate(positioning), energyopt.simulate(csp)
    sa, sb = a.summary()["axes"]["P"], b.summary()["axes"]["P"]
    assert b.summary()["faults"] == [] and b.position[-1, 0] == pytest.approx(0.0, abs=1e-4)
    # the same motion one or two bus cycles later: the same energy to the interpolation's error
    consumed, copper, following = CLOSENESS[interpolation]
    assert sb["consumed_energy_j"] == pytest.approx(sa["consumed_energy_j"], rel=consumed)
    assert sb["copper_loss_j"] == pytest.approx(sa["copper_loss_j"], rel=copper)
    assert sb["max_following_error"] < following
    assert _balance(csp, b) <= 1e-6
    assert sb["energy_j"] == pytest.approx(sum(sb[k] for k in ("mechanical_energy_j", "copper_loss_j", "iron_loss_j",
                                                               "friction_loss_j", "gear_loss_j", "inverter_loss_j",
                                                               "magnetic_energy_change_j")), rel=1e-9)


def test_cubic_fine_interpolation_tracks_closer_than_linear(tmp_path):
    csv_path, _ = _ruckig_stream(tmp_path, 0.5)
    runs = {}
    for interpolation in ("cubic", "linear"):
        doc = pendulum_document("pendulum_csp")
        doc["moves"][0] = {"setpoints": csv_path.name, "interpolation": interpolation, "dwell_s": 0.2}
        runs[interpolation] = energyopt.simulate(energyopt.load_study(write_study(tmp_path, doc, f"{interpolation}.toml")))
    cubic, linear = (runs[k].summary()["axes"]["P"] for k in ("cubic", "linear"))
    assert cubic["max_following_error"] < 0.5 * linear["max_following_error"]
    assert cubic["copper_loss_j"] < linear["copper_loss_j"]


def test_fine_interpolation_is_exact_where_it_must_be():
    """Linear interpolation reproduces a ramp; the cubic Hermite with central-difference slopes reproduces
    a parabola (position, velocity and acceleration) away from the stream's ends -- each shifted by its
    documented latency of one or two bus cycles."""
    k = np.arange(60)
    t = np.linspace(0.02, 0.09, 200)                     # interior, away from both ends
    ramp = Stream(("A",), (0.3 + 2.0 * k * BUS)[:, None], BUS, "linear")
    pos, vel, acc = ramp.sample(0, t)
    np.testing.assert_allclose(pos, 0.3 + 2.0 * (t - BUS), atol=1e-12)
    np.testing.assert_allclose(vel, 2.0, atol=1e-9)
    assert np.all(acc == 0.0)
    parabola = Stream(("A",), (1.5 * (k * BUS) ** 2)[:, None], BUS, "cubic")
    pos, vel, acc = parabola.sample(0, t)
    s = t - 2 * BUS
    np.testing.assert_allclose(pos, 1.5 * s ** 2, atol=1e-12)
    np.testing.assert_allclose(vel, 3.0 * s, atol=1e-9)
    np.testing.assert_allclose(acc, 3.0, atol=1e-6)
    # after the stream the drive holds the last setpoint at rest
    pos, vel, acc = parabola.sample(0, np.array([parabola.duration + 0.01]))
    assert pos[0] == pytest.approx(1.5 * (59 * BUS) ** 2) and vel[0] == 0.0 and acc[0] == 0.0


def _csp_doc(stream: str) -> dict:
    doc = pendulum_document("pendulum_csp")
    doc["moves"][0] = {"setpoints": stream, "dwell_s": 0.1}
    return doc


BAD_STREAMS = {
    "starts_elsewhere": ({"P": np.linspace(0.2, 0.4, 50)}, "starts axis P at 0.2"),
    "too_fast": ({"P": np.concatenate([np.zeros(5), np.full(5, 0.5)])}, "velocity limit"),
    "outside_limits": ({"P": np.linspace(0.0, 4.0, 2000)}, "joint limits"),
    "unknown_axis": ({"Q": np.zeros(5)}, "not an axis"),
}


@pytest.mark.parametrize("case", sorted(BAD_STREAMS))
def test_bad_streams_are_clear_errors(tmp_path, capsys, case):
    columns, phrase = BAD_STREAMS[case]
    _write_csv(tmp_path / "stream.csv", columns)
    study = write_study(tmp_path, _csp_doc("stream.csv"))
    assert main(["simulate", str(study), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "moves[0].setpoints" in err and phrase in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text, phrase", [
    ("time_s,P\n0,0\n0.003,0\n0.004,0\n", "steps of the bus cycle"),
    ("time_s,P\n0,0\n0.002,nan\n0.004,0\n", "finite decimal number"),
    ("t,P\n0,0\n0.002,0\n", "allowed: time_s"),
    ("time_s,P\n0,0\n", "at least two setpoint rows"),
])
def test_malformed_stream_files(tmp_path, capsys, text, phrase):
    (tmp_path / "stream.csv").write_text(text)
    study = write_study(tmp_path, _csp_doc("stream.csv"))
    assert main(["simulate", str(study), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "moves[0].setpoints" in err and phrase in err and "Traceback" not in err


def test_stream_moves_take_no_targets_and_the_limit_optimiser_says_why(tmp_path, capsys):
    _write_csv(tmp_path / "stream.csv", {"P": np.zeros(10)})
    doc = _csp_doc("stream.csv")
    doc["moves"][0]["targets_rad"] = {"P": 0.1}
    assert main(["simulate", str(write_study(tmp_path, doc)), "--out", str(tmp_path / "o1")]) == 2
    assert "moves[0].targets_rad" in capsys.readouterr().err
    assert main(["simulate", str(write_study(tmp_path, _csp_doc("missing.csv"), "s2.toml")),
                 "--out", str(tmp_path / "o2")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["optimise", str(write_study(tmp_path, _csp_doc("stream.csv"), "s3.toml")),
                 "--out", str(tmp_path / "o3")]) == 2
    assert "setpoint stream (CSP)" in capsys.readouterr().err


def test_a_stream_over_the_row_limit_is_refused_while_it_is_read(tmp_path, capsys, monkeypatch):
    """The row limit is counted while the file is read (issue 25): the reader stops at the limit, it does not
    hold a file of any size first. With the limit lowered to 100, a 100 000-row stream: refused, and the reader
    never held more than the limit."""
    from energyopt.motion import setpoints
    monkeypatch.setattr(setpoints, "MAX_ROWS", 100)
    held = []
    real_reader = setpoints.csv.reader

    def counting_reader(fh):
        for k, row in enumerate(real_reader(fh)):
            held.append(k)
            yield row
    monkeypatch.setattr(setpoints.csv, "reader", counting_reader)
    _write_csv(tmp_path / "stream.csv", {"P": np.zeros(100_000)})
    study = write_study(tmp_path, _csp_doc("stream.csv"))
    assert main(["simulate", str(study), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "moves[0].setpoints" in err and "more than 100 rows" in err and "Traceback" not in err
    assert max(held) <= 102                          # the header, 100 rows, and the one that broke the limit
