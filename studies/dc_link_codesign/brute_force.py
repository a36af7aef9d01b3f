"""The hardware decision against brute force: the best of sweep.toml's grid at the table's full speed, priced
with catalogue.toml and hardware.toml's [economics], beside `optimise --vary hardware --objective cost` on
hardware.toml (the same decision space, the same motion).

    energyopt sweep studies/dc_link_codesign/sweep.toml --out out/codesign_sweep
    python studies/dc_link_codesign/brute_force.py out/codesign_sweep/results.parquet

The prices and hours are read from the TOML files here with tomllib, and the cost of each case is computed in
this script from the sweep's own energy column: the optimiser's cost arithmetic is not used for the grid.
"""

import sys
import tomllib
from pathlib import Path

import pyarrow.parquet as pq

HERE = Path(__file__).resolve().parent
SPEED_RAD_S = 12.0


def main(results: str) -> None:
    catalogue = tomllib.loads((HERE / "catalogue.toml").read_text())
    economics = tomllib.loads((HERE / "hardware.toml").read_text())["economics"]
    supply_price = {v["supply"]: v["price_eur"]["value"] for v in catalogue["supplies"].values()}
    chopper_price = {v["chopper"]: v["price_eur"]["value"] for v in catalogue["brake_resistors"].values()}
    module_price = {v["capacitance_f"]["value"]: v["price_eur"]["value"] for v in catalogue["capacitor_modules"].values()}
    module_price[0.0] = 0.0
    fixed = 2 * (supply_price["compact_converter_400v"] + chopper_price["brake_chopper_100ohm"])  # links A2, A3
    rows = [r for r in pq.read_table(results).to_pylist()
            if r["status"] == "ok" and r["parameter.axes.T.max_velocity_rad_s"] == SPEED_RAD_S]
    best = None
    for r in rows:
        price = fixed + supply_price[r["parameter.buses.T.supply"]] + chopper_price[r["parameter.buses.T.chopper"]] \
            + module_price[r["parameter.buses.T.extra_capacitance_f"]]
        cycle_s = r["duration_s"] - 0.1                    # the study's start_delay_s
        cycles = 3600.0 / cycle_s * economics["operating_hours_per_year"] * economics["years"]
        cost = price + r["cycle_energy_j"] / 3.6e6 * economics["energy_price_per_kwh"] * cycles
        if best is None or cost < best[0]:
            best = (cost, r)
    cost, r = best
    print(f"grid: {len(rows)} cases at {SPEED_RAD_S:g} rad/s; the cheapest over the life: {cost:.2f} EUR "
          f"(case {r['case']}: {r['parameter.buses.T.supply']}, {r['parameter.buses.T.chopper']}, "
          f"{r['parameter.buses.T.extra_capacitance_f'] * 1e3:g} mF, {r['cycle_energy_j']:.2f} J a cycle)")
    from energyopt import load_study, optimise
    result = optimise(load_study(HERE / "hardware.toml"), vary="hardware", objective="cost")
    chosen = result.stats["cost"]["optimised"]["total"]
    h = result.stats["hardware"]["T"]
    print(f"--vary hardware --objective cost: {chosen:.2f} EUR ({h['supply']}, {h['brake_resistor']}, "
          f"{h['extra_capacitance_f'] * 1e3:g} mF) after {result.stats['candidates_evaluated']} closed-loop runs; "
          f"{100 * (chosen - cost) / cost:+.3f} % against the grid's best")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/sweep/results.parquet")
