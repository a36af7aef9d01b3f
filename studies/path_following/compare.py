"""The path of studies/path_following timed three ways, in closed loop: the table and figure of the README.

    python studies/path_following/compare.py [OUT_DIR]

Runs the study time-optimal (its default), then uniform-stretched and energy-optimal at 1.3 x the
time-optimal duration (``--set`` overrides of the path move), prints the table and writes timings.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import energyopt  # noqa: E402
from energyopt.optimisers.core import cycle_energy, peak_supply_current  # noqa: E402
from energyopt.motion.path_moves import path_stream  # noqa: E402
from energyopt.model.bus import regeneration_credit_and_voltage  # noqa: E402

HERE = Path(__file__).resolve().parent
STRETCH = 1.3


def timing_info(study, timing, duration):
    move = study.document["moves"][0]["path"]
    names = study.axis_names
    columns = [names.index(a) for a in move["axes"]]
    start = np.array([a.initial_position for a in study.axes])
    return path_stream(str(study.path), "moves[0].path", names, columns, start, np.array(move["waypoints_rad"]),
                       timing, duration, study.mechanics, list(study.axes), study.simulation.bus_cycle_s,
                       *regeneration_credit_and_voltage(study.buses, move["axes"][0]))[1]


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    base = energyopt.load_study(HERE / "study.toml")
    stream = base.moves[0].stream       # the time-optimal move as streamed: TOPP-RA's timing, jerk-smoothed
    optimal = stream.duration - stream.latency_s
    duration = round(STRETCH * optimal, 3)
    runs = {}
    for timing in ("time-optimal", "uniform", "energy-optimal"):
        overrides = [] if timing == "time-optimal" else [f'moves.0.timing="{timing}"', f"moves.0.duration_s={duration}"]
        study = energyopt.load_study(HERE / "study.toml", overrides)
        info = timing_info(study, timing, None if timing == "time-optimal" else duration)
        runs[timing] = (study, energyopt.simulate(study), info)
    print(f"time-optimal path move {optimal:.3f} s (streamed); the others at {STRETCH} x = {duration:.3f} s")
    print(f"{'timing':<16}{'path move [s]':>14}{'cycle grid energy [J]':>23}{'net axes [J]':>14}"
          f"{'chopper [J]':>13}{'peak supply I [A]':>19}{'path peak P [W]':>17}{'solve [ms]':>12}")
    for timing, (study, result, info) in runs.items():
        s = result.summary()
        solve = info.get("energy_solve_s", info["toppra_solve_s"]) * 1e3
        during = (result.time_s >= result.move_starts_s[0]) & (result.time_s <= result.move_ends_s[0])
        path_peak = float(np.max(result.bus_series[0].supply_power_w[during]))
        print(f"{timing:<16}{result.move_ends_s[0] - result.move_starts_s[0]:>14.3f}{cycle_energy(s):>23.2f}"
              f"{s['total_energy_j']:>14.2f}{s['bus']['chopper_energy_j']:>13.2f}{peak_supply_current(result):>19.3f}"
              f"{path_peak:>17.0f}{solve:>12.1f}")
    fig, (ax_s, ax_t, ax_p) = plt.subplots(3, 1, figsize=(9, 10))
    colours = {"time-optimal": "tab:red", "uniform": "tab:blue", "energy-optimal": "tab:green"}
    for timing, (study, result, info) in runs.items():
        c = colours[timing]
        ax_s.plot(info["s_grid"], info["sd"], color=c, label=timing)
        window = (result.time_s >= result.move_starts_s[0]) & (result.time_s <= result.move_ends_s[0] + 0.05)
        t = result.time_s[window] - result.move_starts_s[0]
        for k, name in enumerate(study.axis_names):
            ax_t.plot(t, result.torque_nm[window, k], color=c, lw=1.0, ls=("-", "--", ":")[k],
                      label=f"{timing} {name}" if timing == "time-optimal" or k == 0 else None)
        ax_p.plot(t, result.bus_series[0].supply_power_w[window], color=c, lw=1.0, label=timing)
    ax_s.set(xlabel="path parameter s", ylabel="ds/dt [1/s]", title="timing along the path (before jerk smoothing)")
    ax_t.set(xlabel="time from the move's start [s]", ylabel="motor torque [N m]",
             title="motor torques (A1 solid, A2 dashed, A3 dotted)")
    ax_p.set(xlabel="time from the move's start [s]", ylabel="supply power [W]", title="DC link: power from the grid")
    for ax in (ax_s, ax_t, ax_p):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "timings.png", dpi=100)
    print(f"wrote {out / 'timings.png'}")


if __name__ == "__main__":
    main()
