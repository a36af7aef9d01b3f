"""``optimise --vary sequence``: when each mechanism of a cell starts its cycle, so that braking feeds motoring
and peaks do not stack on the shared DC link.

Decision: the start of each sequence's first move inside the cycle (the first sequence stays where it is: in
periodic operation only the differences matter), on the bus-cycle grid; each sequence keeps its own timing
(moves after one another with their dwells). Precedence (``after``) is a constraint: the waiting move may start
no earlier than its move's end plus the delay, so in every candidate the sequences run as planned.

Fast tier: mechanisms that share no mechanics meet only on the DC link, so each sequence's DC power over one
steady cycle is taken once from a closed-loop run and shifted in time (a circular shift of the periodic
profile, on the bus grid) for every candidate; the links are then evaluated by the quasi-static periodic model
of :func:`energyopt.sim.fast.periodic_link_totals`, vectorised over candidates. The search over the offsets is
exhaustive on the bus grid when that is small (EXHAUSTIVE_LIMIT) and otherwise seeded: random combinations,
then coordinate sweeps from the best. The best distinct candidates are simulated in closed loop (periodic
steady state) and the closed loop decides, as for the limits.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import time

import numpy as np

from ..errors import ArgumentError, InputError
from ..sim.fast import periodic_link_totals, study_limits
from ..sim.standby import coil_power_w
from .core import (OptimisationResult, Report, cycle_energy, objective_value, peak_supply_current, score,
                   select_closed_loop, stretched, study_document)
from ..motion.sequences import move_durations, returns_to_start, schedule_cell
from ..sim.simulate import simulate
from ..study import Study


#: the reports of this module's kinds (core.Report; the registry's Kinds carry them)
SEQUENCE_REPORT = Report("Sequencing", ("sequences",))
SPEEDS_REPORT = Report("Sequencing and speeds", ("sequences",))

#: above this many offset combinations on the bus grid the search is differential evolution, not exhaustive
EXHAUSTIVE_LIMIT = 20_000
#: candidates re-simulated in closed loop (besides the baseline)
CLOSED_LOOP_CANDIDATES = 4
#: candidates per fast-tier evaluation
FAST_CHUNK = 64
#: the most combinations of free move orders searched
MAX_ORDER_VARIANTS = 120
#: the most memory the table of shifted profiles may take [bytes] (beyond it, profiles are shifted per candidate)
ROW_TABLE_BYTES = 256 * 1024 ** 2
#: the larger search: random offset combinations, then coordinate sweeps from the best few
RANDOM_CANDIDATES = 4096
SWEEP_STARTS = 4
SWEEP_ROUNDS = 2


def rigid_schedule(study: Study):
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
    dwells = [m.dwell_s for m in study.moves]
    starts, _ = schedule_cell(study.sequences, [p[1].duration for p in planned], dwells, sim.bus_cycle_s,
                              str(study.path))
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


def _search(fast: "OffsetEvaluator", seed: int) -> tuple[np.ndarray, np.ndarray, str]:
    """The fast tier's search over one order's offsets: (candidate first-move starts (C, n_seq), scores, method)."""
    T, bus, G = fast.study.simulation.cycle_time_s, fast.bus, fast.grid_points
    base = fast.base_starts
    n_free = len(fast.study.sequences) - 1
    if G ** n_free <= EXHAUSTIVE_LIMIT:
        grid = np.array(list(itertools.product(range(G), repeat=n_free)), dtype=float) * bus
        candidates = _starts(base, grid, T)
        return candidates, fast.evaluate(candidates)[0], \
            f"exhaustive over {len(grid)} offset combinations on the {bus * 1e3:g} ms bus grid"
    # seeded random starts in one batch, then coordinate sweeps (each free offset over the whole grid, the
    # others held) from the best few: every evaluation a large batch, where the fast tier is fastest
    rng = np.random.default_rng(seed)
    pool = [rng.integers(0, G, size=(RANDOM_CANDIDATES, n_free)).astype(float) * bus]
    scores = [fast.evaluate(_starts(base, pool[0], T))[0]]
    for best in pool[0][np.argsort(scores[0])[:SWEEP_STARTS]]:
        point = best.copy()
        for _ in range(SWEEP_ROUNDS):
            for d in range(n_free):
                trial = np.repeat(point[None], G, axis=0)
                trial[:, d] = np.arange(G) * bus
                sc = fast.evaluate(_starts(base, trial, T))[0]
                pool.append(trial)
                scores.append(sc)
                point = trial[int(np.argmin(sc))].copy()
    return _starts(base, np.vstack(pool), T), np.concatenate(scores), \
        (f"{RANDOM_CANDIDATES} random offset combinations (seed {seed}) and coordinate sweeps from the best "
         f"{SWEEP_STARTS} on the {bus * 1e3:g} ms bus grid")


def order_variants(study: Study) -> list[tuple[dict[str, tuple[str, ...]], Study]]:
    """The study in every allowed order of its sequences' free moves (free_order), the declared order first:
    (move names in order per sequence, study). Orders after which a sequence would not return to its start,
    or would not fit in the cycle, are left out."""
    choices = [[None] + [o for o in seq.orders() if o != seq.free] if seq.free else [None] for seq in study.sequences]
    out = []
    for combination in itertools.product(*choices):
        sequences = tuple(seq if o is None else seq.reordered(o) for seq, o in zip(study.sequences, combination))
        if not all(returns_to_start(seq, study.moves, study.axes) for seq in sequences):
            continue
        variant = dataclasses.replace(study, sequences=sequences)
        starts, ends = rigid_schedule(variant)              # its own timing, without waits: the offsets decide those
        dwells = [m.dwell_s for m in study.moves]
        if any(ends[seq.moves[-1]] + dwells[seq.moves[-1]] - starts[seq.moves[0]] > study.simulation.cycle_time_s + 1e-9
               for seq in sequences if seq.moves):
            continue
        out.append(({seq.name: seq.names for seq in sequences}, variant))
    if len(out) > MAX_ORDER_VARIANTS:
        raise InputError(str(study.path), "sequences", f"the free orders give {len(out)} combinations; allowed: at "
                         f"most {MAX_ORDER_VARIANTS} (fewer moves in free_order)")
    return out


def optimise_sequence(study: Study, *, objective: str = "energy", weight: float = 1.0, seed: int = 0,
                      progress=None) -> OptimisationResult:
    """The sequences' offsets (and, where free_order allows, the order of their moves) that minimise the
    steady cycle's grid energy, its peak supply current or E / E0 + weight * I / I0 (module docstring)."""
    if objective not in ("energy", "peak-current", "weighted"):
        raise ArgumentError("objective", f"is {objective!r}; allowed: energy, peak-current, weighted")
    if len(study.sequences) < 2 or study.simulation.cycle_time_s is None:
        raise InputError(str(study.path), "sequences", "{{vary=sequence}} times parallel sequences; this study has "
                         f"{len(study.sequences)}; allowed: a study with two or more [sequences.<name>]")
    t_start = time.perf_counter()
    sim = study.simulation
    T, bus = sim.cycle_time_s, sim.bus_cycle_s
    baseline = simulate(study)
    norm = (cycle_energy(baseline.summary()), peak_supply_current(baseline))
    variants = order_variants(study)
    pool = []                                       # (score, variant index, first-move starts)
    evaluators, method, evaluated, fast_s = [], "", 0, 0.0
    for v, (_, variant) in enumerate(variants):
        fast = OffsetEvaluator(variant, baseline, objective, weight, norm)
        clock = time.perf_counter()
        candidates, scores, method = _search(fast, seed)
        fast_s += time.perf_counter() - clock
        evaluated += fast.evaluated
        evaluators.append(fast)
        pool += [(float(sc), v, tuple(c)) for sc, c in zip(scores, candidates) if sc < 10.0]
    if progress:
        progress("fast tier", min(p[0] for p in pool) if pool else math.inf, evaluated, fast_s)
    chosen = _distinct_best(pool, bus, len(variants))     # closed loop: these, and the study
    base_starts = evaluators[0].base_starts
    runs = {"baseline": (0, list(base_starts), baseline)}
    for n_cand, (_, v, st) in enumerate(chosen):
        runs[f"candidate {n_cand + 1}"] = (v, list(st), simulate(_with_starts(variants[v][1], list(st))))
    best, (v_best, starts, optimised) = select_closed_loop(
        "sequence", runs, lambda run: run[2], lambda name, run: score(run[2], objective, norm, weight))
    figures = _run_figures(study, runs, evaluators, variants)
    order = variants[v_best][0]
    stats = {"method": method + "; the best distinct candidates re-simulated in closed loop, the closed loop deciding",
             "seed": seed, "chosen": best, "candidates": figures, "orders_evaluated": len(variants),
             "sequence": {"offsets_s": {seq.name: float(t) for seq, t in zip(study.sequences, starts)},
                          "baseline_offsets_s": {seq.name: float(t) for seq, t in zip(study.sequences, base_starts)},
                          "order": {k: list(names) for k, names in order.items()},
                          "baseline_order": {seq.name: list(seq.names) for seq in study.sequences}},
             "fast_tier_candidates": evaluated, "fast_tier_seconds": fast_s,
             "candidates_per_second": evaluated / max(fast_s, 1e-9), "wall_time_s": time.perf_counter() - t_start}
    limits = study_limits(study)
    written = _written(study, limits, variants[v_best][1], starts)
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=T, baseline=baseline,
                              optimised=optimised, baseline_limits=limits, limits=limits, optimised_document=written,
                              stats=stats, vary="sequence", report=SEQUENCE_REPORT)


def _distinct_best(pool: list, bus: float, orders: int) -> list:
    """The best distinct feasible fast-tier candidates (on the bus grid), and the best of each other order."""
    pool = sorted(pool, key=lambda p: p[0])
    chosen, seen = [], set()
    for sc, v, st in pool:
        key = (v, tuple(np.round(np.array(st) / bus).astype(int)))
        if key in seen:
            continue
        if len(chosen) < CLOSED_LOOP_CANDIDATES or all(c[1] != v for c in chosen):
            seen.add(key)
            chosen.append((sc, v, st))
        if len(chosen) >= CLOSED_LOOP_CANDIDATES + orders - 1:
            break
    return chosen


def _run_figures(study: Study, runs: dict, evaluators: list, variants: list) -> dict:
    """Each closed-loop run's starts, order and figures, beside the fast tier's for the same candidate."""
    figures = {}
    for name, (v, st, r) in runs.items():
        fast_figures = evaluators[v].evaluate(np.array([st]))
        figures[name] = {"first_move_starts_s": {seq.name: float(t) for seq, t in zip(study.sequences, st)},
                         "order": {k: list(names) for k, names in variants[v][0].items()},
                         "cycle_energy_j": cycle_energy(r.summary()), "peak_supply_current_a": peak_supply_current(r),
                         "chopper_energy_j": _chopper(r), "faults": r.summary()["faults"],
                         "fast_tier": {k: float(x[0]) for k, x in zip(("score", "energy_j", "peak_supply_current_a"),
                                                                       fast_figures[:3])}}
    return figures


def _written(study: Study, limits, chosen: Study, starts) -> dict:
    """The optimum as a study document: each sequence's offset on the bus grid, a free order by the moves' names."""
    sim = study.simulation
    T, bus = sim.cycle_time_s, sim.bus_cycle_s
    written = study_document(study, limits, T, keep_moves=True)
    for seq, chosen_seq, t in zip(study.sequences, chosen.sequences, starts):
        table = written["sequences"][seq.name]
        table["offset_s"] = float(round(t / bus) * bus % T)
        if chosen_seq.moves != seq.moves:          # the chosen order of the free moves, by their names
            first = min(seq.moves)
            table["moves"] = [table["moves"][k - first] for k in chosen_seq.moves]
    return written


class OffsetEvaluator:
    """The fast tier of --vary sequence (module docstring): built from the study and its closed-loop baseline,
    :meth:`evaluate` scores candidate first-move starts (C, n_seq) [s] on the bus grid."""

    def __init__(self, study: Study, baseline, objective: str = "energy", weight: float = 1.0,
                 norm: tuple[float, float] | None = None):
        """``baseline``: the study's closed-loop result, for the objective's normalisation unless ``norm``
        (E0 [J], I0 [A]) is given."""
        sim = study.simulation
        self.study, self.objective, self.weight = study, objective, weight
        T, self.bus = sim.cycle_time_s, sim.bus_cycle_s
        self.base_starts = np.array(_actual_starts(study))
        self.rel_starts, self.rel_ends = rigid_schedule(study)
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
        self.norm = norm or (cycle_energy(baseline.summary()), peak_supply_current(baseline))
        self.coils_j = coil_power_w(study) * float(study.simulation.cycle_time_s or 0.0)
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
        energy = energy + self.coils_j                                    # the brake coils, as the closed loop counts
        violation = _precedence_violation(self.study, self.rel_starts, self.rel_ends, first_starts)
        self.evaluated += C
        value = objective_value(self.objective, energy, peak, self.norm, self.weight)
        return np.where(violation > 1e-9, 10.0 + violation, value), energy, peak, violation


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
    return float(sum(b.energies["e_chopper"][-1] for b in result.bus_series))



#: speed factors of the joint limits-and-sequence search: a sequence's v, a, j limits scaled by k, k^2, k^3
#: (its drive profiles slowed by exactly 1/k)
STRETCH_FACTORS = (0.8, 0.6)
#: the speed levels each move then tries on its own (relative to its sequence's factor)
MOVE_FACTORS = (0.8, 0.6)


def _stretched(study: Study, factors: dict[str, float], move_factors: dict[int, float] | None = None) -> Study:
    """The study with each named sequence's positioning moves slowed by its factor k (limits k, k^2, k^3),
    each move further by its own factor in ``move_factors`` (by flat index; the product at most 1)."""
    moves = list(study.moves)
    for seq in study.sequences:
        for m in seq.moves:
            k = min(1.0, factors.get(seq.name, 1.0) * (move_factors or {}).get(m, 1.0))
            if k != 1.0 and not moves[m].streamed:
                moves[m] = stretched(moves[m], k)
    return dataclasses.replace(study, moves=tuple(moves))


def _fits(study: Study) -> bool:
    starts, ends = rigid_schedule(study)
    dwells = [m.dwell_s for m in study.moves]
    return all(ends[seq.moves[-1]] + dwells[seq.moves[-1]] - starts[seq.moves[0]] <= study.simulation.cycle_time_s + 1e-9
               for seq in study.sequences if seq.moves)


def _speed(factors: dict[str, float], move_factors: dict[int, float], seq, m: int) -> float:
    return min(1.0, factors.get(seq.name, 1.0) * move_factors.get(m, 1.0))


def optimise_limits_and_sequence(study: Study, *, objective: str = "energy", weight: float = 1.0, seed: int = 0,
                                 progress=None) -> OptimisationResult:
    """``--vary limits,sequence``: the offsets (and free orders) of the sequences together with how fast each
    sequence and each of its moves goes, by coordinate descent: from the sequencing optimum at the study's
    limits, each sequence in turn is slowed by each of STRETCH_FACTORS (its moves' v, a, j limits scaled by k,
    k^2, k^3, where its moves and dwells still fit in the cycle) and the offsets searched again; then each
    positioning move in turn tries MOVE_FACTORS of its sequence's speed (at most the study's own), the offsets
    searched again for each. A change is kept when the closed loop scores it better."""
    t_start = time.perf_counter()
    best = optimise_sequence(study, objective=objective, weight=weight, seed=seed)
    baseline = best.baseline                        # the study as it is (each variant's own is slowed)
    norm = (cycle_energy(baseline.summary()), peak_supply_current(baseline))

    def score_of(result) -> float:
        return score(result.optimised, objective, norm, weight) if not result.optimised.summary()["faults"] else math.inf

    factors, move_factors = {seq.name: 1.0 for seq in study.sequences}, {}
    best_score = score_of(best)
    tried = [{"factors": dict(factors), "move_factors": {}, "score": best_score}]

    def trial(new_factors, new_move_factors, label):
        nonlocal best, best_score, factors, move_factors
        variant = _stretched(study, new_factors, new_move_factors)
        if not _fits(variant):
            return
        result = optimise_sequence(variant, objective=objective, weight=weight, seed=seed)
        s = score_of(result)
        tried.append({"factors": dict(new_factors), "move_factors": dict(new_move_factors), "score": s})
        if progress:
            progress(label, s, len(tried), time.perf_counter() - t_start)
        if s < best_score - 1e-12:
            best, best_score, factors, move_factors = result, s, dict(new_factors), dict(new_move_factors)

    for seq in study.sequences:
        for k in STRETCH_FACTORS:
            trial({**factors, seq.name: k}, move_factors, f"{seq.name} at {k:g} x speed")
    for seq in study.sequences:
        for m, name in zip(seq.moves, seq.names):
            if study.moves[m].streamed:
                continue
            start = move_factors.get(m, 1.0)
            for k in MOVE_FACTORS:
                level = start * k
                if _speed(factors, {m: level}, seq, m) == _speed(factors, {m: start}, seq, m):
                    continue
                trial(factors, {**move_factors, m: level}, f"{seq.name}.{name} at {level:g} x its sequence's speed")
    written = _speed_document(study, best.optimised_document, factors, move_factors)
    stats = dict(best.stats)
    stats.update({"method": "coordinate descent over each sequence's speed, then each move's (limits x k, k^2, k^3), "
                            "with the offsets searched again for each; " + best.stats["method"],
                  "speed_factors": factors,
                  "move_speed_factors": {f"{seq.name}.{name}": _speed(factors, move_factors, seq, m)
                                         for seq in study.sequences for m, name in zip(seq.moves, seq.names)
                                         if not study.moves[m].streamed},
                  "speed_trials": tried, "wall_time_s": time.perf_counter() - t_start})
    return OptimisationResult(study=study, objective=objective, weight=weight, cycle_time_s=best.cycle_time_s,
                              baseline=baseline, optimised=best.optimised, baseline_limits=best.baseline_limits, limits=best.limits,
                              optimised_document=written, stats=stats, vary="limits,sequence",
                              report=SPEEDS_REPORT)


def _speed_document(study: Study, document: dict, factors: dict[str, float], move_factors: dict[int, float]) -> dict:
    """The sequencing optimum's document with each move's chosen speed as its limits, per axis."""
    written = copy.deepcopy(document)
    by_name = {a.name: a for a in study.axes}
    order = {seq.name: [t.get("name") for t in written["sequences"][seq.name]["moves"]] for seq in study.sequences}
    for seq in study.sequences:
        for m, name in zip(seq.moves, seq.names):
            k = _speed(factors, move_factors, seq, m)
            if k == 1.0 or study.moves[m].streamed:
                continue
            move = written["sequences"][seq.name]["moves"][order[seq.name].index(name)
                                                          if name in order[seq.name] else m - min(seq.moves)]
            for key, attr, power in (("max_velocity_rad_s", "max_velocity", 1), ("max_acceleration_rad_s2",
                                                                                 "max_acceleration", 2),
                                     ("max_jerk_rad_s3", "max_jerk", 3)):
                own = move.get(key, {})
                move[key] = {a: (own[a] if isinstance(own, dict) and a in own else
                                 (own if isinstance(own, (int, float)) else getattr(by_name[a], attr))) * k ** power
                             for a in move["targets_rad"]}
    return written
