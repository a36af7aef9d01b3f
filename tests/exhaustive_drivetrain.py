"""The exhaustive closed-loop search over a drive-train catalogue that tests/test_drivetrain.py holds the
optimiser's search to: every train of every decided axis against every train of the others, each a closed-loop
run of the study with those trains (loaded as a study file is), judged by its own faults and sizing verdict.
Written apart from the optimiser's search (which screens, shortlists and descends axis by axis): what they share
is the study loader and the simulator. A worker function for a process pool (the pairs split over the cores)."""

from __future__ import annotations

import itertools
from pathlib import Path

#: closed-loop runs simulated together in one batch
BATCH = 48


def all_pairs(n: int) -> list[tuple[int, int]]:
    """Every (train of the first axis, train of the second) by index."""
    return list(itertools.product(range(n), range(n)))


def run_pairs(study_path: str, pairs: list[tuple[int, int]]) -> list[tuple]:
    """Each pair's (i, j, cycle energy [J], cycle time [s], within every limit and without a fault) for the
    first two decided axes of the study at ``study_path``; a pair the loader refuses is (i, j, None, None,
    False)."""
    import energyopt
    from energyopt.errors import InputError
    from energyopt.optimisers.drivetrain import trains, with_drivetrain
    from energyopt.sim.setup import study_setup
    from energyopt.sim.simulate import simulate_batch
    from energyopt.sim.sizing import sizing

    study = energyopt.load_study(Path(study_path))
    options = trains(study.drivetrain)
    first, second = study.drivetrain.axes[:2]
    out = []
    for start in range(0, len(pairs), BATCH):
        chunk, variants = pairs[start:start + BATCH], []
        for i, j in chunk:
            try:
                variant = with_drivetrain(study, {first: options[i], second: options[j]}, decision=False)
                study_setup(variant)
                variants.append(((i, j), variant))
            except InputError:
                out.append((i, j, None, None, False))
        results = simulate_batch([v for _, v in variants])
        for ((i, j), variant), result in zip(variants, results):
            verdicts = [v for v in sizing(variant, result) if v.axis in (first, second)]
            ok = not result.summary()["faults"] and all(u.utilisation <= 1.0 for v in verdicts for u in v.limits)
            out.append((i, j, result.cycle_energy_j, result.duration_s - variant.simulation.start_delay_s, ok))
    return out
