"""The online twin beside an emulated machine: residuals and false alarms on normal cycles, a friction fault
found on its axis, bad frames survived and counted, the same log live over UDP and from a replay file."""

from __future__ import annotations

import json
import math
import signal
import struct
import threading

import numpy as np
import pytest

import energyopt
from conftest import REFERENCE_STUDY
from energyopt.online import (CSP, Frame, Twin, decode, emulated_frames, encode, listen_udp, read_replay, replay_rows,
                              run_frames, send_udp)


@pytest.fixture(scope="module")
def study():
    return energyopt.load_study(REFERENCE_STUDY)


def test_on_40_normal_noisy_cycles_the_twin_keeps_each_cycles_energy_within_half_a_percent_and_never_alarms(study):
    """(An hour of such frames, 1763 cycles, is benchmarked in docs/online.md: no flag either.)"""
    machine_energy: list[float] = []
    frames = emulated_frames(study, noise_a=0.01, seed=1, cycles=40, energy_out=machine_energy)
    twin = Twin(study, mode="tracking")
    rows = run_frames(twin, frames)
    assert len(rows) == len(frames) and twin.counts["frames"] == len(frames)
    per_cycle = len(frames) // 40
    twin_energy = np.array([sum(r[f"{a}.energy_j"] for a in study.axis_names) for r in rows])
    machine = np.array(machine_energy)
    for c in range(1, 40):
        i0, i1 = c * per_cycle - 1, (c + 1) * per_cycle - 1
        twin_cycle, machine_cycle = twin_energy[i1] - twin_energy[i0], machine[i1] - machine[i0]
        assert twin_cycle == pytest.approx(machine_cycle, rel=0.005)
    assert not any(r[f"{a}.anomaly"] for r in rows for a in study.axis_names)


def test_friction_up_30_percent_on_one_axis_is_flagged_on_that_axis_within_half_a_second(study):
    frames = emulated_frames(study, noise_a=0.01, seed=2, cycles=6, inject={"axis": "A2", "friction": 1.3, "from_s": 6.0})
    rows = run_frames(Twin(study), frames)
    first = next(r["time_s"] for r in rows if r["A2.anomaly"])
    assert 6.0 <= first <= 6.5
    assert not any(r["A3.anomaly"] for r in rows)
    assert not any(r["A2.anomaly"] for r in rows if r["time_s"] < 6.0)


def test_ten_thousand_bad_frames_are_survived_and_counted_exactly(study):
    good = emulated_frames(study, cycles=2)
    rng = np.random.default_rng(0)
    stream, expected = [], {"magic": 0, "length": 0, "axis_count": 0, "not_finite": 0, "duplicate": 0,
                            "out_of_order": 0}
    bad_total = 0
    for k, data in enumerate(good):
        stream.append(data)
        for _ in range(10 if k % 2 else 0):          # 10 bad frames after every other good one: 10 210 in all
            kind = rng.choice(list(expected))
            if kind == "magic":
                stream.append(b"XXXX" + data[4:])
            elif kind == "length":
                stream.append(data[:int(rng.integers(0, len(data)))])
            elif kind == "axis_count":
                stream.append(data[:16] + struct.pack("<H", 7) + data[18:])      # the axis count field
            elif kind == "not_finite":
                f = decode(data, 2, 1)
                f.command[0, 0] = math.nan
                stream.append(encode(f))
            else:                                    # the good frame again (duplicate) or an older one (late)
                stream.append(data if kind == "duplicate" else good[max(k - 3, 0)] if k >= 3 else data)
                if kind == "out_of_order" and k < 3:
                    kind = "duplicate"
            expected[kind] += 1
            bad_total += 1
    twin = Twin(study, learn_frames=200)
    rows = run_frames(twin, stream)
    twin.finish()                                    # the stream's end: a frame still held off the line counts
    assert bad_total >= 10_000
    assert len(rows) == len(good)                    # every good frame used, none of the bad ones
    assert twin.counts["frames"] == len(stream)
    assert {k: twin.counts[k] for k in expected} == expected
    from energyopt.online import MAX_EVENTS
    assert twin.counts["missing"] == 0 and len(twin.events) == min(bad_total, MAX_EVENTS)
    # frames lost on the way: counted from the sequence numbers, the command held
    lossy = Twin(study, learn_frames=200)
    kept = [data for k, data in enumerate(good) if k % 10 != 5]
    run_frames(lossy, kept)
    assert lossy.counts["missing"] == len(good) - len(kept)


def _write_replay(frames, study, path):
    """The frames as a CSV replay file (the rows energyopt.online.replay_rows gives, as emulate writes them)."""
    import csv
    rows = replay_rows(frames, study)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_the_live_stream_over_udp_and_its_replay_file_give_the_same_log(study, tmp_path):
    frames = emulated_frames(study, noise_a=0.01, seed=3, cycles=2)
    live_twin = Twin(study, learn_frames=200)
    listening = threading.Event()
    result = {}

    def listen():
        result["rows"] = []
        listen_udp(live_twin, "127.0.0.1", 15099, idle_s=2.0, first_s=30.0, ready=listening.set,
                   on_row=result["rows"].append)

    thread = threading.Thread(target=listen)
    thread.start()
    assert listening.wait(10)
    send_udp(frames, "127.0.0.1", 15099)
    thread.join(60)
    assert live_twin.counts["frames"] == len(frames)          # nothing lost on the way
    path = _write_replay(frames, study, tmp_path / "replay.csv")
    replayed = run_frames(Twin(study, learn_frames=200), read_replay(path, study))
    assert replayed == result["rows"]


def test_frames_round_trip_through_their_format(study):
    f = Frame(7, 0.014, np.full(2, CSP), np.zeros(2, dtype=int), np.array([[0.1, math.nan, math.nan, math.nan],
                                                                         [0.2, 1.0, 2.0, 3.0]]),
              np.array([[0.1, 0.0, 1.5], [0.2, 0.1, -0.5]]), np.array([[565.0, math.nan]]))
    data = encode(f)
    assert len(data) == 24 + 2 * 64 + 16
    g = decode(data, 2, 1)
    assert g.sequence == 7 and g.time_s == 0.014 and np.array_equal(g.measured, f.measured)
    assert np.array_equal(g.command[:, 0], f.command[:, 0])


def _published(twin, row) -> bytes:
    """The result datagram the twin's UDP publisher sends for ``row``, as a receiver gets it."""
    import socket

    from energyopt.online import UdpPublisher
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as receiver:
        receiver.bind(("127.0.0.1", 0))
        receiver.settimeout(5)
        udp = UdpPublisher("127.0.0.1", receiver.getsockname()[1], twin)
        udp.publish(row)
        data, _ = receiver.recvfrom(4096)
        udp.close()
    return data


def test_results_are_published_over_udp_and_an_opc_ua_client_reads_the_energy(study):
    import struct as st

    from energyopt.online import RESULT_AXIS, RESULT_HEADER
    twin = Twin(study, learn_frames=50)
    rows = run_frames(twin, emulated_frames(study, cycles=1)[:120])
    data = _published(twin, rows[-1])
    magic, seq, t, n, _ = RESULT_HEADER.unpack_from(data)
    current, torque, power, energy, residual, score, temperature, flag = RESULT_AXIS.unpack_from(data, RESULT_HEADER.size)
    assert magic == b"EOR1" and seq == rows[-1]["sequence"] and n == 2
    assert energy == rows[-1]["A2.energy_j"] and current == rows[-1]["A2.current_a"]
    assert st.unpack_from("<I", data, RESULT_HEADER.size + 2 * RESULT_AXIS.size)[0] == twin.counts["frames"]
    pytest.importorskip("asyncua", reason="the OPC UA server is the optional extra energyopt[online]")
    from asyncua.sync import Client

    from energyopt.online.opcua import OpcUaPublisher
    server = OpcUaPublisher("opc.tcp://127.0.0.1:48431/energyopt/", twin)
    try:
        server.publish(rows[-1])
        server.flush()
        with Client("opc.tcp://127.0.0.1:48431/energyopt/") as client:
            ns = client.get_namespace_index("urn:energyopt:online")
            node = client.nodes.objects.get_child([f"{ns}:energyopt", f"{ns}:A2", f"{ns}:Energy_J"])
            assert node.read_value() == pytest.approx(rows[-1]["A2.energy_j"])
            temperature = client.nodes.objects.get_child([f"{ns}:energyopt", f"{ns}:A2", f"{ns}:WindingTemperature_C"])
            assert 40.0 <= temperature.read_value() < 140.0          # the virtual sensor: ambient + I2t rise
    finally:
        server.close()


def test_the_loss_split_virtual_sensor_closes_the_books(study):
    """Per axis, the twin's net DC energy is the sum of its mechanical work and the reported losses."""
    twin = Twin(study, learn_frames=50)
    row = run_frames(twin, emulated_frames(study, cycles=1))[-1]
    from energyopt.sim.closed_loop import S as states
    for k, a in enumerate(study.axis_names):
        losses = sum(row[f"{a}.{loss}_loss_j"] for loss in ("copper", "iron", "friction", "gear", "inverter"))
        mechanical = twin.x[k, states["e_mechanical"]] + twin.x[k, states["e_magnetic"]]
        assert row[f"{a}.energy_j"] == pytest.approx(losses + mechanical, rel=1e-9, abs=1e-9)


def test_each_rows_numbers_follow_from_the_frame_and_the_twins_state_by_their_definitions(study):
    """The row's per-frame arithmetic (a compiled function of the twin) against its definitions, computed here:
    residual = measured - predicted current (NaN where not measured, which must not reach the score), DC power =
    the energy's change over the frame, a link's power = its drives' plus its standby, the score zero while
    learning, then finite."""
    frames = []
    for k, data in enumerate(emulated_frames(study, noise_a=0.01, seed=3, cycles=1)):
        frame = decode(data, len(study.axes), len(study.buses))
        if k % 7 == 3:
            frame.measured[1, 2] = math.nan                      # A3's current not measured on this frame
        frames.append(encode(frame))
    twin = Twin(study, mode="tracking", learn_frames=200)
    rows, states = [], []
    for data in frames:
        frame = decode(data, twin.n, twin.nb)
        rows += twin.advance(frame)
        states.append((frame.measured.copy(), twin.x.copy()))
    from energyopt.sim.closed_loop import S as states_of
    standby = {b.name: b.supply.standby_power_w for b in study.buses}
    for k, (row, (measured, x)) in enumerate(zip(rows, states)):
        for j, a in enumerate(study.axis_names):
            assert row[f"{a}.current_a"] == x[j, states_of["i"]]
            residual = measured[j, 2] - x[j, states_of["i"]]
            assert (math.isnan(row[f"{a}.residual_a"]) and math.isnan(residual)) or row[f"{a}.residual_a"] == residual
            assert math.isfinite(row[f"{a}.score"]) and (k >= 200 or row[f"{a}.score"] == 0.0)
            if k:
                dt = row["time_s"] - rows[k - 1]["time_s"]
                change = row[f"{a}.energy_j"] - rows[k - 1][f"{a}.energy_j"]
                assert row[f"{a}.dc_power_w"] == pytest.approx(change / dt, rel=1e-9, abs=1e-9)
        for b in study.buses:
            drives = sum(row[f"{a}.dc_power_w"] for a in b.axes)
            assert row[f"{b.name}.dc_power_w"] == pytest.approx(drives + standby[b.name], rel=1e-12, abs=1e-12)
    assert sum(math.isnan(r["A3.residual_a"]) for r in rows) == len(rows[3::7])


def test_positioning_commands_are_interpolated_by_the_twins_drives_like_the_simulators(study):
    """Mode 1: the study's moves sent as positioning commands (target, limits, start toggle); the twin's
    drives plan each profile themselves. One run costs what the closed-loop simulation of the same study
    costs (its interpolator at the controller cycle, the twin's sampled per frame), within 2 %."""
    frames = emulated_frames(study, noise_a=0.01, seed=4, cycles=3, command="positioning")
    twin = Twin(study)                       # learns on two cycles, judges the third
    rows = run_frames(twin, frames)
    assert twin.counts["not_finite"] == 0 and not any(r["A2.anomaly"] or r["A3.anomaly"] for r in rows)
    per_run = len(rows) // 3
    energy = sum(rows[per_run - 1][f"{a}.energy_j"] for a in study.axis_names)
    assert energy == pytest.approx(energyopt.simulate(study).summary()["total_energy_j"], rel=0.02)
    assert twin.x[:, 0] == pytest.approx([a.initial_position for a in study.axes], abs=1e-3)


@pytest.mark.parametrize("inject, axes", [({"payload_kg": 8.0, "from_s": 6.0}, {"A2", "A3"}),
                                          ({"axis": "A2", "encoder": "stuck", "from_s": 6.0}, {"A2"})])
def test_a_payload_change_and_a_stuck_encoder_are_flagged_within_half_a_second(study, inject, axes):
    """A heavier part (5 kg -> 8 kg: both axes carry it) and A2's measured position frozen (the tracking
    twin is pulled off and its currents leave the machine's)."""
    rows = run_frames(Twin(study, mode="tracking"),
                      emulated_frames(study, noise_a=0.01, seed=5, cycles=5, inject=inject))
    first = {a: next((r["time_s"] for r in rows if r[f"{a}.anomaly"]), None) for a in study.axis_names}
    assert all(t is None or t >= 6.0 for t in first.values())
    for a in axes:
        assert first[a] is not None and first[a] <= 6.5


def _frames_from_simulation(result, study, *, offset=0.0, delay=0, current_factor=None):
    """A machine's stream made from a closed-loop simulation, encoded from docs/online.md's frame table alone (not
    energyopt's encoder): CSP setpoints (the simulator's interpolator output), measured position, velocity and
    current, one frame per bus cycle; ``offset`` added to every encoder [rad], the measurements ``delay`` frames
    late, ``current_factor = (axis index, factor, from_s)`` scaling one axis' measured current."""
    bus = study.simulation.bus_cycle_s
    rows = [int(round(t / result.step_s)) for t in np.arange(bus, result.time_s[-1] + 1e-9, bus)]
    frames = []
    for k, i in enumerate(rows):
        j = rows[max(k - delay, 0)]
        t = k * bus + bus
        data = struct.pack("<4sIdHHI", b"EOF1", k, t, len(study.axes), 0, 0)
        for a in range(len(study.axes)):
            current = result.current_a[j, a]
            if current_factor and a == current_factor[0] and t >= current_factor[2]:
                current *= current_factor[1]
            data += struct.pack("<BB6x7d", 2, 0, result.position_command[i, a], math.nan, math.nan, math.nan,
                                result.position[j, a] + offset, result.velocity[j, a], current)
        data += b"".join(struct.pack("<2d", math.nan, math.nan) for _ in study.buses)
        frames.append(data)
    return frames


@pytest.fixture(scope="module")
def four_cycles(study):
    """The study's move list run four times over, simulated: a clean stream of four cycles."""
    import dataclasses
    repeated = dataclasses.replace(study, moves=tuple(study.moves) * 4)
    return repeated, energyopt.simulate(repeated)


@pytest.mark.parametrize("change", [{}, {"offset": 0.01}, {"offset": 1e-4}, {"delay": 1}])
def test_tracking_keeps_the_energy_books_with_encoder_offsets_and_late_measurements(study, four_cycles, change):
    """Tracking follows the machine through the twin's own drives, so it adds no energy: on a clean stream from
    the simulator, with a 0.01 rad or 1e-4 rad encoder offset or measurements one bus cycle late, each axis'
    energy equals the free-running twin's and the simulation's within 1 %, and no frame is flagged (the baseline
    learns on the first two cycles and judges the other two)."""
    repeated, result = four_cycles
    frames = _frames_from_simulation(result, repeated, **change)
    simulated = {a: result.energy_j[-1, k] for k, a in enumerate(study.axis_names)}
    for mode in ("free", "tracking"):
        rows = run_frames(Twin(study, mode=mode), frames)
        for a in study.axis_names:
            assert rows[-1][f"{a}.energy_j"] == pytest.approx(simulated[a], rel=0.01), (mode, a)
        assert not any(r[f"{a}.anomaly"] for r in rows for a in study.axis_names), mode


def test_a_current_twenty_percent_up_is_flagged_on_its_axis_within_eight_milliseconds(study, four_cycles):
    """A fault in the last cycle, while A3 draws current (its largest there, 10 ms before): the z-score sees
    the jump within a few frames, on that axis only."""
    repeated, result = four_cycles
    last = result.time_s >= 0.75 * result.time_s[-1]
    start = round(float(result.time_s[last][np.argmax(np.abs(result.current_a[last, 1]))]) - 0.01, 3)
    rows = run_frames(Twin(study, mode="tracking"), _frames_from_simulation(result, repeated,
                                                                            current_factor=(1, 1.2, start)))
    first = {a: next((r["time_s"] for r in rows if r[f"{a}.anomaly"]), None) for a in study.axis_names}
    assert first[study.axis_names[0]] is None
    assert first[study.axis_names[1]] is not None and start + 0.002 - 1e-9 <= first[study.axis_names[1]] <= start + 0.008


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_the_twin_is_a_service_a_pause_holds_it_and_a_signal_keeps_every_frame(study, four_cycles, tmp_path, signum):
    """`energyopt online --listen` as a plant runs it: a stream from a sender other than emulate, a pause of 3 s
    in it (longer than the old idle exit), then the rest, then SIGTERM (a service manager's stop) or SIGINT:
    exit 0 within 5 s, online.json written saying so, and every frame the twin took on disk in the log (any
    datagram the loaded machine's UDP dropped counted as missing)."""
    import os
    import subprocess
    import sys
    import time

    import pyarrow.parquet as pq
    from conftest import REPO, with_default_sigint
    repeated, result = four_cycles
    frames = _frames_from_simulation(result, repeated)[:3000]
    out, port = tmp_path / "twin", 15000 + signum * 7
    proc = subprocess.Popen([sys.executable, "-m", "energyopt", "online", str(REFERENCE_STUDY), "--listen",
                             f"udp://127.0.0.1:{port}", "--out", str(out), "--quiet"],
                            env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=with_default_sigint)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and "listening on" not in proc.stderr.readline():
            pass                                      # the twin loads and listens
        # paced as a plant sends, at twice its bus cycle's rate: a burst of 1500 datagrams overflows the kernel's
        # receive buffer (capped by net.core.rmem_max) whenever the twin falls a few ms behind, and UDP drops
        send_udp(frames[:1500], "127.0.0.1", port, realtime_period_s=0.001)
        time.sleep(3.0)                               # the machine pauses
        send_udp(frames[1500:], "127.0.0.1", port, realtime_period_s=0.001)
        time.sleep(2.0)
        assert proc.poll() is None, "the twin ended on a pause: " + proc.communicate()[1][-2000:]
        clock = time.perf_counter()
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:                       # a failed run leaves no twin holding the port
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0 and time.perf_counter() - clock < 5.0, stderr
    summary = json.loads((out / "online.json").read_text())
    assert summary["stopped_by"] == signal.Signals(signum).name and "Traceback" not in stderr
    logged = sum(pq.read_metadata(path).num_rows for path in summary["log_files"])
    counts = summary["frames"]
    assert logged == counts["frames"]                 # every frame the twin took is on disk
    # UDP may drop a datagram when the machine is loaded (the kernel caps the receive buffer): the twin counts
    # each one it misses by its sequence, so taken + missing is what was sent (the very last one has no successor
    # to reveal it), and a loss stays rare
    missing = counts.get("missing", 0)
    assert len(frames) - 1 <= counts["frames"] + missing <= len(frames) and missing <= len(frames) // 100, counts


def _with_header(data: bytes, sequence: int | None = None, time_s: float | None = None) -> bytes:
    """A frame with its header's sequence number or time replaced (docs/online.md: <4sIdHHI)."""
    magic, seq, t, n, flags, reserved = struct.unpack_from("<4sIdHHI", data)
    return struct.pack("<4sIdHHI", magic, seq if sequence is None else sequence, t if time_s is None else time_s,
                       n, flags, reserved) + data[24:]


def _with_axis_value(data: bytes, axis: int, field: int, value: float) -> bytes:
    """A frame with one float of an axis block replaced (docs/online.md: <BB6x7d, field 0 = setpoint ... 6 =
    measured current)."""
    out = bytearray(data)
    struct.pack_into("<d", out, 24 + 64 * axis + 8 + 8 * field, value)
    return bytes(out)


def test_one_wild_frame_neither_blinds_nor_poisons_the_twin(study, four_cycles):
    """A frame 1e308 s or 5 s ahead, a NaN frame, 1e308 in a measured velocity and, while the baseline learns, in
    a current: each counted once in one kind, every other frame used, predictions finite, and a later current
    fault still flagged."""
    repeated, result = four_cycles
    clean = _frames_from_simulation(result, repeated)
    last = result.time_s >= 0.75 * result.time_s[-1]
    start = round(float(result.time_s[last][np.argmax(np.abs(result.current_a[last, 1]))]) - 0.01, 3)
    faulty = _frames_from_simulation(result, repeated, current_factor=(1, 1.2, start))
    stream = list(faulty)
    t_of = lambda k: struct.unpack_from("<d", clean[k], 8)[0]
    stream[100] = _with_header(clean[100], time_s=1e308)
    stream[300] = _with_header(clean[300], time_s=t_of(300) + 5.0)
    stream[400] = _with_axis_value(clean[400], 0, 5, 1e308)        # measured velocity
    stream[500] = _with_axis_value(clean[500], 1, 6, 1e308)        # measured current, while learning
    stream[700] = _with_header(clean[700], time_s=math.nan)
    twin = Twin(study, mode="tracking")
    rows = run_frames(twin, stream)
    twin.finish()
    bad = {k: v for k, v in twin.counts.items() if k != "frames" and v}
    assert bad == {"out_of_order": 2, "implausible": 2, "not_finite": 1}, bad
    assert len(rows) == len(stream) - 5
    assert all(math.isfinite(r[f"{a}.current_a"]) for r in rows for a in study.axis_names)
    first = next(r["time_s"] for r in rows if r["A3.anomaly"])
    assert start < first <= start + 0.02 and not any(r["A2.anomaly"] for r in rows)


def test_a_machine_restart_and_sequence_wrap_around_keep_the_twin_running(study, four_cycles):
    """The sequence counter wrapping past 2^32 - 1 is no gap; a machine that restarts (sequence and time back
    to the start) is one resynchronisation, after which every frame is used."""
    repeated, result = four_cycles
    clean = _frames_from_simulation(result, repeated)[:1200]
    wrapped = [_with_header(data, sequence=(2 ** 32 - 600 + k) % 2 ** 32) for k, data in enumerate(clean)]
    twin = Twin(study)
    assert len(run_frames(twin, wrapped)) == len(wrapped)
    assert all(v == 0 for k, v in twin.counts.items() if k != "frames")
    restart = clean[:800] + clean[:400]
    twin = Twin(study)
    rows = run_frames(twin, restart)
    twin.finish()
    assert len(rows) == len(restart) and twin.counts["resync"] == 1
    assert sum(v for k, v in twin.counts.items() if k not in ("frames", "resync")) == 0


def test_the_result_datagram_has_the_counts_in_the_order_the_docs_give(study):
    """The result frame decoded by docs/online.md's own words: the header, the axis blocks, then the frames
    received and the bad-frame counts in the order the docs list them."""
    import re

    from conftest import REPO
    text = (REPO / "docs" / "online.md").read_text()
    order = re.findall(r"`(\w+)`", re.search(r"bad-frame counts in this order: (.*?)\.", text, re.S).group(1))
    frames = emulated_frames(study, cycles=1)[:300]
    stream = frames[:100] + [frames[99], b"XXXX" + frames[100][4:], frames[100][:30]] + frames[100:200] + frames[210:]
    twin = Twin(study, learn_frames=50)
    data = _published(twin, run_frames(twin, stream)[-1])
    counts = struct.unpack_from(f"<{1 + len(order)}I", data, 20 + 64 * len(study.axes))
    assert len(data) == 20 + 64 * len(study.axes) + 4 * (1 + len(order))
    decoded = dict(zip(["frames"] + order, counts))
    assert decoded == twin.counts
    assert decoded["duplicate"] == 1 and decoded["magic"] == 1 and decoded["length"] == 1 and decoded["missing"] == 10


@pytest.mark.parametrize("command", ["csp", "positioning"])
def test_a_replay_file_of_either_command_mode_gives_the_rows_of_the_live_stream(study, tmp_path, command):
    """What `emulate --replay-file` writes, replayed, is the stream it sent: mode 1's targets, limits and start
    toggles included (the positioning replay used to come back all not_finite)."""
    frames = emulated_frames(study, noise_a=0.01, seed=9, cycles=1, command=command)
    path = _write_replay(frames, study, tmp_path / "replay.csv")
    live = run_frames(Twin(study), frames)
    replayed_twin = Twin(study)
    replayed = run_frames(replayed_twin, read_replay(path, study))
    assert all(v == 0 for k, v in replayed_twin.counts.items() if k != "frames")
    assert len(replayed) == len(live) == len(frames)
    for a in study.axis_names:
        assert [r[f"{a}.energy_j"] for r in replayed] == pytest.approx([r[f"{a}.energy_j"] for r in live], rel=1e-12)


def test_emulate_writes_parquet_for_a_parquet_name_and_runs_the_study_its_set_changes(study, tmp_path, capsys):
    """`emulate --replay-file X.parquet` is a Parquet file (it used to be CSV under that name) that replays to the
    stream; `--set` slows the machine's moves (more frames for the same moves); the links' supply current is
    measured (identify --what losses reads it: tests/test_identify.py); a bad --set is exit 2, nothing written."""
    from energyopt.cli import main
    import pyarrow.parquet as pq
    path = tmp_path / "slow.parquet"
    assert main(["emulate", str(REFERENCE_STUDY), "--send", "udp://127.0.0.1:9", "--set", "axes.A2.max_velocity_rad_s=1.0",
                 "--set", "axes.A3.max_velocity_rad_s=1.0", "--replay-file", str(path)]) == 0
    table = pq.read_table(path).to_pydict()
    frames = read_replay(path, study)
    assert len(frames) == len(table["time_s"]) > len(emulated_frames(study))
    current, voltage = np.array(table["bus.supply_current_a"]), np.array(table["bus.voltage_v"])
    assert np.all(np.isfinite(current)) and np.all(np.isfinite(voltage)) and current.max() > 0.1
    assert main(["emulate", str(REFERENCE_STUDY), "--send", "udp://127.0.0.1:9", "--set", "axes.A2.max_velocity_rad_s=-1",
                 "--replay-file", str(tmp_path / "bad.parquet")]) == 2
    assert "--set" in capsys.readouterr().err and not (tmp_path / "bad.parquet").exists()


def test_the_secure_opc_ua_server_takes_only_encrypted_sessions_of_its_users(study, tmp_path):
    """Secure mode: a certificate made with the cryptography package, a users file of password hashes. A client
    with its own certificate, Basic256Sha256 SignAndEncrypt and a listed user's password reads the energy; the
    same without a password, with a wrong one, or without security at all is refused; the server offers no
    policy None endpoint and no anonymous token."""
    pytest.importorskip("asyncua", reason="the OPC UA server is the optional extra energyopt[online]")
    from asyncua import ua
    from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256
    from asyncua.sync import Client

    from energyopt.online.opcua import OpcUaPublisher, OpcUaSecurity, make_certificate, password_hash, read_users
    certificate, key = make_certificate(tmp_path / "server", "127.0.0.1")
    client_certificate, client_key = make_certificate(tmp_path / "client", "127.0.0.1")
    users = tmp_path / "users.toml"
    users.write_text(f'[users]\noperator = "{password_hash("s3cret-pass", iterations=10_000)}"\n')
    twin = Twin(study, learn_frames=50)
    rows = run_frames(twin, emulated_frames(study, cycles=1)[:120])
    url = "opc.tcp://127.0.0.1:48433/energyopt/"
    server = OpcUaPublisher(url, twin, OpcUaSecurity(certificate, key, read_users(users)))

    def session(user=None, password=None, secure=True):
        client = Client(url, timeout=5)
        if secure:
            client.set_security(SecurityPolicyBasic256Sha256, str(client_certificate), str(client_key),
                                server_certificate=str(certificate), mode=ua.MessageSecurityMode.SignAndEncrypt)
        if user:
            client.set_user(user)
            client.set_password(password)
        return client
    try:
        server.publish(rows[-1])
        server.flush()
        with session("operator", "s3cret-pass") as client:
            ns = client.get_namespace_index("urn:energyopt:online")
            node = client.nodes.objects.get_child([f"{ns}:energyopt", f"{ns}:A2", f"{ns}:Energy_J"])
            assert node.read_value() == pytest.approx(rows[-1]["A2.energy_j"])
            endpoints = client.get_endpoints()
        assert {e.SecurityPolicyUri.rsplit("#", 1)[-1] for e in endpoints} == {"Basic256Sha256"}
        tokens = {t.TokenType for e in endpoints for t in e.UserIdentityTokens}
        assert tokens == {ua.UserTokenType.UserName}
        for user, password, secure in (("operator", "wrong", True), (None, None, True), ("operator", "s3cret-pass", False)):
            with pytest.raises(Exception) as refused:
                with session(user, password, secure) as client:
                    client.nodes.objects.get_child([f"{ns}:energyopt"]).read_browse_name()
            reason = f"{type(refused.value).__name__} {refused.value}"     # refused by the server, not by chance
            assert ("Bad" in reason) if secure else ("No matching endpoints" in reason), reason
    finally:
        server.close()


@pytest.mark.parametrize("options, named", [
    (["--threshold", "-1"], "--threshold"), (["--threshold", "nan"], "--threshold"),
    (["--idle", "0"], "--idle"), (["--idle", "-5"], "--idle"), (["--learn-frames", "0"], "--learn-frames"),
    (["--opcua", "opc.tcp://:4840/x"], "--opcua"), (["--opcua", "opc.tcp://127.0.0.1/x"], "--opcua"),
    (["--opcua", "opc.tcp://127.0.0.1:99999"], "--opcua"), (["--opcua-key", "k.pem"], "--opcua-key"),
])
def test_online_options_out_of_range_are_one_clear_error(tmp_path, capsys, options, named):
    from energyopt.cli import main
    assert main(["online", str(REFERENCE_STUDY), "--replay", str(tmp_path / "none.csv"), *options,
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"energyopt: error: {named}"), err
    assert "allowed" in err[0] or "goes with" in err[0], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("spec, ok", [
    ("joint_2:mass=2@0", True), ("joint_3:mass=-1.5@0.5", True), ("*:resistance=1.3@0", True),
    ("joint_9:mass=2@0", False), ("joint_2:mass=-50@0", False), ("joint_2:mass=2000@0", False),
    ("A2:mass=2@0", False), ("joint_2:mass=two@0", False),
])
def test_emulate_takes_the_inject_specs_the_docs_give_and_refuses_the_rest(tmp_path, capsys, spec, ok):
    from energyopt.cli import main
    replay = tmp_path / "r.csv"
    status = main(["emulate", str(REFERENCE_STUDY), "--send", "udp://127.0.0.1:9", "--inject", spec,
                   "--replay-file", str(replay)])
    err = capsys.readouterr().err
    assert status == (0 if ok else 2) and "Traceback" not in err
    assert replay.exists() == ok and (ok or "--inject" in err)
