"""The power-saving modes' figures of issue 33, measured in this process (docs/standby.md quotes them).

    python benchmarks/standby.py           # the reference study: standby alone, the rule of thumb, compositions
    python benchmarks/standby.py --cell    # also the cell's every decision together (about 5 min)

Each line: the decision, the cycle energy as written and optimised (closed loop, the brake coils in the books,
the same cycle time), the saving, the chopper energy, the wall time, and the optimum re-simulated from its
written study (the relative difference).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import energyopt as eo

REPO = Path(__file__).resolve().parents[1]


def measure(study, vary: str) -> None:
    start = time.perf_counter()
    result = eo.optimise(study, vary=vary, seed=0) if "sequence" in vary or "limits" in vary else \
        eo.optimise(study, vary=vary)
    wall = time.perf_counter() - start
    again = eo.simulate(result.optimised_study).cycle_energy_j
    chopper = sum(b.chopper_energy_j for b in result.optimised.buses.values())
    e0, e1 = result.baseline.cycle_energy_j, result.optimised.cycle_energy_j
    print(f"{study.name:<16} {vary:<38} {e0:8.2f} J -> {e1:8.2f} J  {100 * (e0 - e1) / e0:5.1f} %  chopper "
          f"{chopper:6.2f} J  {wall:6.1f} s  re-simulated {abs(again - e1) / e1:.1e}", flush=True)
    if vary == "standby":
        rule = result.stats["rule_of_thumb"]["cycle_energy_j"]
        print(f"{'':<16} {'rule of thumb (brake in every dwell)':<38} {e0:8.2f} J -> {rule:8.2f} J  "
              f"{100 * (e0 - rule) / e0:5.1f} %", flush=True)


def main(argv: list[str]) -> int:
    reference = eo.load_study("pick_and_place")
    for vary in ("standby", "limits", "trajectory", "limits,standby", "trajectory,standby"):
        measure(reference, vary)
    if "--cell" in argv:
        cell = eo.load_study(REPO / "studies" / "cell_sequencing" / "codesign.toml")
        for vary in ("standby", "hardware,trajectory,sequence,standby"):
            measure(cell, vary)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
