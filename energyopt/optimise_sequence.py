"""``optimise --vary sequence``: when each mechanism of a cell starts its cycle, so that braking feeds motoring
and peaks do not stack on the shared DC link.

Decision: the start of each sequence's first move inside the cycle (the first sequence stays where it is: in
periodic operation only the differences matter), on the bus-cycle grid; each sequence keeps its own timing
(moves after one another with their dwells). Precedence (``after``) is a constraint: the waiting move may start
no earlier than its move's end plus the delay, so in every candidate the sequences run as planned.

Fast tier: mechanisms that share no mechanics meet only on the DC link, so each sequence's DC power over one
steady cycle is taken once from a closed-loop run and shifted in time (a circular shift of the periodic
profile, on the bus grid) for every candidate; the links are then evaluated by the quasi-static periodic model
of :func:`energyopt.fast.periodic_link_totals`, vectorised over candidates. The search over the offsets is
exhaustive on the bus grid when that is small (EXHAUSTIVE_LIMIT) and otherwise seeded: random combinations,
then coordinate sweeps from the best. The best distinct candidates are simulated in closed loop (periodic
steady state) and the closed loop decides, as for the limits.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time

import numpy as np

from .errors import InputError
from .fast import periodic_link_totals, study_limits
from .optimise import OptimisationResult, cycle_energy, peak_supply_current, study_document
from .sequences import move_durations, schedule_cell
from .simulate import simulate
from .study import Study

#: above this many offset combinations on the bus grid the search is differential evolution, not exhaustive
EXHAUSTIVE_LIMIT = 20_000
#: candidates re-simulated in closed loop (besides the baseline)
CLOSED_LOOP_CANDIDATES = 4
#: candidates per fast-tier evaluation
FAST_CHUNK = 64
#: the most memory the table of shifted profiles may take [bytes] (beyond it, profiles are shifted per candidate)
ROW_TABLE_BYTES = 256 * 1024 ** 2
#: the larger search: random offset combinations, then coordinate sweeps from the best few
RANDOM_CANDIDATES = 4096
SWEEP_STARTS = 4
SWEEP_ROUNDS = 2


def _rigid(study: Study):
    """Each sequence's own timing, its first move at 0: per sequence (relative starts, ends) of its moves
    (bus-cycle rounding as the schedule's), and the span to its last dwell's end [s]."""
    sim = study.simulation
    names = study.axis_names
    initial = np.array([a.initial_position for a in study.axes])
    planned = move_durations(names, initial, list(study.moves), study.sequences, str(study.path))
    durations = [p[1].duration for p in planned]
    free = tuple(dataclasses.replace(seq, offset_s=0.0, after=(None,) * len(seq.moves)) for seq in study.sequences)
    starts, ends = schedule_cell(free, durations, [m.dwell_s for m in study.moves], sim.bus_cycle_s, str(study.path))
    return starts, ends


def _actual_starts(study: Study) -> list[float]:
    """The first move's start of each sequence in the study's own schedule (waits included) [s]."""
    sim = study.simulation
    initial = np.array([a.initial_position for a in study.axes])
    planned = move_durations(study.axis_names, initial, list(study.moves), study.sequences, str(study.path))
    starts, _ = schedule_cell(study.sequences, [p[1].duration for p in planned], [m.dwell_s for m in study.moves],
                              sim.bus_cycle_s, str(study.path))
    return [starts[seq.moves[0]] if seq.moves else seq.offset_s for seq in study.sequences]


def _rigid_study(study: Study, first_starts: list[float]) -> Study:
    """The study with each sequence's first move at ``first_starts`` and no waits (the schedule the fast tier
    shifts); with the precedence met by the starts, the same schedule as the study with its ``after``."""
    sequences = tuple(dataclasses.replace(seq, offset_s=float(t) % study.simulation.cycle_time_s,
                                          after=(None,) * len(seq.moves))
                      for seq, t in zip(study.sequences, first_starts))
    return dataclasses.replace(study, sequences=sequences)


def _precedence_violation(study: Study, rel_starts, rel_ends, first_starts: np.ndarray) -> np.ndarray:
    """How far (s, summed) candidate first-move starts (C, n_seq) break the precedence constraints."""
    owner = {k: s for s, seq in enumerate(study.sequences) for k in seq.moves}
    violation = np.zeros(first_starts.shape[0])
    for seq in study.sequences:
        for k, dep in zip(seq.moves, seq.after):
            if dep is None:
                continue
            j, delay = dep
            start = first_starts[:, owner[k]] + rel_starts[k]
            ready = first_starts[:, owner[j]] + math.ceil(rel_ends[j] / study.simulation.bus_cycle_s - 1e-9) \
                * study.simulation.bus_cycle_s + delay
            violation += np.clip(ready - start, 0.0, None)
    return violation


def optimise_sequence(study: Study, *, objective: str = "energy", weight: float = 1.0, seed: int = 0,
                      progress=None) -> OptimisationResult:
    """The sequences' offsets that minimise the steady cycle's grid energy, its peak supply current or
    E / E0 + weight * I / I0 (module docstring)."""
    if objective not in ("energy", "peak-current", "weighted"):
        raise InputError("--objective", "", f"is {objective!r}; allowed: energy, peak-current, weighted")
    if len(study.sequences) < 2 or study.simulation.cycle_time_s is None:
        raise InputError(str(study.path), "sequences", "--vary sequence times parallel sequences; this study has "
                         f"{len(study.sequences)}; allowed: a study with two or more [sequences.<name>]")
    t_start = time.perf_counter()
    sim = study.simulation
    T, bus = sim.cycle_time_s, sim.bus_cycle_s
    baseline = simulate(study)
    fast = OffsetEvaluator(study, baseline, objective, weight)
    base_starts, grid_points = fast.base_starts, fast.grid_points
    evaluate = fast.evaluate
    n_free = len(study.sequences) - 1
    clock = time.perf_counter()
    if grid_points ** n_free <= EXHAUSTIVE_LIMIT:
        grid = np.array(list(itertools.product(range(grid_points), repeat=n_free)), dtype=float) * bus
        candidates = _starts(base_starts, grid, T)
        scores = np.concatenate([evaluate(chunk)[0] for chunk in np.array_split(candidates, max(len(grid) // 4000, 1))])
        method = f"exhaustive over {len(grid)} offset combinations on the {bus * 1e3:g} ms bus grid"
    else:
        # seeded random starts in one batch, then coordinate sweeps (each free offset over the whole grid,
        # the others held) from the best few: every evaluation a large batch, where the fast tier is fastest
        rng = np.random.default_rng(seed)
        pool = [rng.integers(0, grid_points, size=(RANDOM_CANDIDATES, n_free)).astype(float) * bus]
        scores_pool = [evaluate(_starts(base_starts, pool[0], T))[0]]
        for best in pool[0][np.argsort(scores_pool[0])[:SWEEP_STARTS]]:
            point = best.copy()
            for _ in range(SWEEP_ROUNDS):
                for d in range(n_free):
                    trial = np.repeat(point[None], grid_points, axis=0)
                    trial[:, d] = np.arange(grid_points) * bus
                    sc = evaluate(_starts(base_starts, trial, T))[0]
                    pool.append(trial)
                    scores_pool.append(sc)
                    point = trial[int(np.argmin(sc))].copy()
        grid = np.vstack(pool)
        candidates = _starts(base_starts, grid, T)
        scores = np.concatenate(scores_pool)
        method = (f"{RANDOM_CANDIDATES} random offset combinations (seed {seed}) and coordinate sweeps from the best "
                  f"{SWEEP_STARTS} on the {bus * 1e3:g} ms bus grid")
    fast_s = time.perf_counter() - clock
    rate = fast.evaluated / max(fast_s, 1e-9)
    if progress:
        progress("fast tier", float(np.min(scores)), fast.evaluated, fast_s)
    # closed loop: the best distinct feasible candidates, and the baseline
    order = np.argsort(scores)
    chosen_rows, seen = [], set()
    for r in order:
        key = tuple(np.round(candidates[r] / bus).astype(int))
        if scores[r] >= 10.0 or key in seen:
            continue
        seen.add(key)
        chosen_rows.append(r)
        if len(chosen_rows) == CLOSED_LOOP_CANDIDATES:
            break
    runs = {"baseline": (list(base_starts), baseline)}
    for n_cand, r in enumerate(chosen_rows):
        starts = list(candidates[r])
        runs[f"candidate {n_cand + 1}"] = (starts, simulate(_with_starts(study, starts)))
    e_fast = {}
    e0, i0 = fast.norm

    def score(result):
        e, i = cycle_energy(result.summary()) / e0, peak_supply_current(result) / i0
        return {"energy": e, "peak-current": i, "weighted": e + weight * i}[objective]

    valid = {name: v for name, v in runs.items() if not v[1].summary()["faults"]}
    best = min(valid, key=lambda name: score(valid[name][1]))
    starts, optimised = valid[best]
    for name, (st, _) in runs.items():
        e_fast[name] = {k: float(v[0]) for k, v in zip(("score", "energy_j", "peak_supply_current_a"),
                                                          evaluate(np.array([st]))[:3])}
    figures = {name: {"first_move_starts_s": {seq.name: float(t) for seq, t in zip(study.sequences, st)},
                      "cycle_energy_j": cycle_energy(r.summary()), "peak_supply_current_a": peak_supply_current(r),
                      "chopper_energy_j": _chopper(r), "faults": r.summary()["faults"], "fast_tier": e_fast[name]}
               for name, (st, r) in runs.items()}
    offsets = {seq.name: float(t) for seq, t in zip(study.sequences, starts)}
    stats = {"method": method + "; the best distinct candidates re-simulated in closed loop, the closed loop deciding",
             "seed": seed, "chosen": best, "candidates": figures,
             "sequence": {"offsets_s": offsets, "baseline_offsets_s": {seq.name: float(t) for seq, t in
                                                                      zip(study.sequences, base_starts)},
                          "order": {seq.name: list(seq.names) for seq in study.sequences}},
             "fast_tier_candidates": fast.evaluated, "fast_tier_seconds": fast_s, "candidates_per_second": rate,
             "wall_time_s": time.perf_counter() - t_start}
    limits = study_limits(study)
    written = study_document(study, limits, T, keep_moves=True)
    for seq, t in zip(study.sequences, starts):
        written["sequences"][seq.name]["offset_s"] = float(round(t / bus) * bus % T)
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=T, baseline=baseline,
                              optimised=optimised, baseline_limits=limits, limits=limits, optimised_study=written,
                              stats=stats, vary="sequence")


class OffsetEvaluator:
    """The fast tier of --vary sequence (module docstring): built from the study and its closed-loop baseline,
    :meth:`evaluate` scores candidate first-move starts (C, n_seq) [s] on the bus grid."""

    def __init__(self, study: Study, baseline, objective: str = "energy", weight: float = 1.0):
        sim = study.simulation
        self.study, self.objective, self.weight = study, objective, weight
        T, self.bus = sim.cycle_time_s, sim.bus_cycle_s
        self.base_starts = np.array(_actual_starts(study))
        self.rel_starts, self.rel_ends = _rigid(study)
        # per-sequence DC power over one steady cycle of the rigid schedule at the baseline's starts
        profile_run = simulate(_rigid_study(study, list(self.base_starts)))
        steps = int(round(T / sim.step_s))
        power = profile_run.power_w[1:steps + 1]                           # mean power of each step [W]
        names = study.axis_names
        n_seq, n_bus = len(study.sequences), len(study.buses)
        owned = {a for seq in study.sequences for a in seq.axes}
        rest = np.zeros((n_bus, steps))                                    # axes in no sequence: as they are
        loads = np.zeros((n_seq, n_bus, steps))                            # each sequence from a start at 0
        for b, link in enumerate(study.buses):
            rest[b] = power[:, [names.index(a) for a in link.axes if a not in owned]].sum(axis=1)
            for s, seq in enumerate(study.sequences):
                cols = [names.index(a) for a in seq.axes if a in link.axes]
                if cols:
                    loads[s, b] = np.roll(power[:, cols].sum(axis=1), -int(round(self.base_starts[s] / sim.step_s)))
        # on the bus grid (offsets are whole bus cycles): each bus cycle's mean power
        self.grid_points = int(round(T / self.bus))
        per_bus = int(round(self.bus / sim.step_s))
        self.loads = loads.reshape(n_seq, n_bus, self.grid_points, per_bus).mean(axis=3)
        self.rest = rest.reshape(n_bus, self.grid_points, per_bus).mean(axis=2)
        # every circular shift of every profile, once: a candidate's load is then a sum of row lookups
        # (rows[s, b, k] = loads[s, b] delayed by k bus cycles), far faster than gathering element by element
        G = self.grid_points
        self.rows = None
        if n_seq * n_bus * G * G * 8 <= ROW_TABLE_BYTES:
            lag = (np.arange(G)[None, :] - np.arange(G)[:, None]) % G       # [k, i] = i - k
            self.rows = self.loads[:, :, lag]                               # (n_seq, n_bus, G, G)
        self.norm = (cycle_energy(baseline.summary()), peak_supply_current(baseline))
        self.evaluated = 0

    def evaluate(self, first_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(score, steady-cycle grid energy [J], peak supply current [A], precedence violation [s]) per candidate;
        a candidate that breaks precedence scores 10 + its violation. Evaluated in chunks of FAST_CHUNK
        candidates, small enough for the temporaries to stay in cache (measured: 3.7x the rate of 16 000 at once)."""
        parts = [self._evaluate(first_starts[k:k + FAST_CHUNK]) for k in range(0, len(first_starts), FAST_CHUNK)]
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))

    def _evaluate(self, first_starts: np.ndarray):
        C = first_starts.shape[0]
        total = np.repeat(self.rest[None], C, axis=0)                     # (C, n_bus, grid points)
        idx = np.arange(self.grid_points)
        for s in range(len(self.study.sequences)):
            shift = np.round(first_starts[:, s] / self.bus).astype(int) % self.grid_points
            if self.rows is not None:
                total += self.rows[s][:, shift].transpose(1, 0, 2)
            else:
                rolled = (idx[None, :] - shift[:, None]) % self.grid_points    # (C, grid points)
                total += self.loads[s][:, rolled].transpose(1, 0, 2)
        energy, peak, _ = periodic_link_totals(self.study, total, self.bus)
        violation = _precedence_violation(self.study, self.rel_starts, self.rel_ends, first_starts)
        self.evaluated += C
        e0, i0 = self.norm
        score = {"energy": energy / e0, "peak-current": peak / i0,
                 "weighted": energy / e0 + self.weight * peak / i0}[self.objective]
        return np.where(violation > 1e-9, 10.0 + violation, score), energy, peak, violation


def _starts(base_starts: np.ndarray, offsets: np.ndarray, T: float) -> np.ndarray:
    """First-move starts (C, n_seq): the first sequence where it is, the others ``offsets`` (C, n_seq - 1) after it."""
    return np.column_stack([np.full(len(offsets), base_starts[0]), (base_starts[0] + offsets) % T])


def _with_starts(study: Study, first_starts: list[float]) -> Study:
    """The study with each sequence's offset at the given first-move start (its ``after`` kept: met by
    construction, so it does not delay anything)."""
    T, bus = study.simulation.cycle_time_s, study.simulation.bus_cycle_s
    sequences = tuple(dataclasses.replace(seq, offset_s=float(round(t / bus) * bus % T))
                      for seq, t in zip(study.sequences, first_starts))
    return dataclasses.replace(study, sequences=sequences)


def _chopper(result) -> float:
    return float(sum(b.energies["e_chopper"][-1] for b in result.buses))

