"""The sweep file (docs/sweep.md): a base study, parameters by their dotted paths, each a list of values, a range
with a count (linear or log) or, for a sampled design, a range to sample; the design is the full grid, the zipped
lists or a space-filling sample (scipy.stats.qmc: Sobol or Latin hypercube, seeded). Everything is checked before
any case runs."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..model.schema import Table, check_depth, read_toml, short_text
from ..study import shipped_study_files


DESIGNS = ("grid", "zip", "sobol", "lhs")
ACTIONS = ("simulate", "optimise")
MAX_CASES = 1_000_000

# ------------------------------------------------------------------------------------------ the sweep file
#: a sweep optimises every case: the limit optimiser's search is smaller by default than on the command line
SWEEP_DEFAULTS = {"generations": 20, "population": 6}


def _optimise_options(ot: Table) -> dict[str, Any]:
    """``[sweep.optimise]``: vary, objective and the kind's options by their keyword names (registry.KINDS), each
    checked before any case runs; an option the kind does not take is an error naming it."""
    from ..optimisers.core import OBJECTIVES, OPTIONS
    from ..optimisers.registry import check_options, kind
    try:
        entry = kind(ot.string("vary", "limits"))
    except InputError as exc:
        raise ot.error("vary", exc.problem) from None
    options: dict[str, Any] = {"vary": entry.name, "objective": ot.string("objective", "energy", choices=OBJECTIVES)}
    given = {name: ot.raw(name) for name in ot.keys() if name not in ("vary", "objective")}
    for name in given:
        if name not in OPTIONS or name == "progress":
            raise ot.error(name, f"unknown option; allowed: vary, objective, "
                           f"{', '.join(o for o in entry.options if o != 'progress')}")
        try:
            check_options(entry, {name: given[name]})
        except InputError as exc:
            raise ot.error(name, exc.problem) from None
    defaults = {k: v for k, v in SWEEP_DEFAULTS.items() if k in entry.options and k not in given}
    ot.finish()
    return {**options, **defaults, **given}


def read_sweep(path: str | Path) -> dict[str, Any]:
    """The validated sweep of a sweep file: base study path, cases (list of {path: value}), action and options."""
    path = Path(path)
    return sweep_from_document(read_toml(path), path)


def sweep_from_document(document: dict[str, Any], path: Path) -> dict[str, Any]:
    """The validated sweep of a sweep document (``path``: its file, for messages and the relative study path)."""
    check_depth(document, str(path))
    top = Table(document, str(path))
    st = top.table("sweep")
    study = st.string("study")
    base = (path.parent / study).resolve()
    if not base.is_file() and not Path(study).suffix:
        base = shipped_study_files().get(study, base)
    if not base.is_file():
        raise st.error("study", f"is {study!r}: no such file (relative to {path.name}); allowed: a study TOML file "
                       "or a shipped study's name")
    design = st.string("design", "grid", choices=DESIGNS)
    seed = st.integer("seed", 0, ge=0, le=2 ** 31 - 1)
    samples = st.integer("samples", 64, ge=1, le=MAX_CASES) if design in ("sobol", "lhs") else None
    action = st.string("action", "simulate", choices=ACTIONS)
    options = {}
    if st.has("optimise"):
        ot = st.table("optimise")
        options = _optimise_options(ot)
    st.finish()
    tables = top.list_of_tables("parameters")
    if not tables:
        raise top.error("parameters", "at least one [[parameters]] table is required")
    params = [_parameter(pt, design) for pt in tables]
    outputs_t = top.table("outputs", {})
    keep = outputs_t.raw("keep", None)
    if keep is not None and (not isinstance(keep, list) or not all(isinstance(x, str) for x in keep)):
        raise outputs_t.error("keep", "allowed: a list of output column names")
    outputs_t.finish()
    top.finish()
    _check_paths(path, base, params)
    cases = _design(path, design, params, samples, seed)
    if len(cases) > MAX_CASES:
        raise InputError(str(path), "parameters", f"give {len(cases)} cases; allowed: at most {MAX_CASES}")
    return {"path": path, "study": base, "design": design, "action": action, "options": options,
            "parameters": [p["path"] for p in params], "cases": cases, "keep": keep}


def _parameter(pt: Table, design: str) -> dict[str, Any]:
    """One ``[[parameters]]`` table: its dotted path and its values, or its range (with a count on a grid or
    zip design: the values; sampled otherwise)."""
    name = pt.string("path")
    if not name or any(not part for part in name.split(".")):
        raise pt.error("path", f"is {name!r}; allowed: a dotted field path of the study, e.g. bus.extra_capacitance_f")
    kinds = [kind for kind in ("values", "range") if pt.has(kind)]
    if len(kinds) != 1:
        raise pt.error("values", "give either values = [...] or range = [low, high] (with count, or sampled)")
    if kinds[0] == "values":
        values = pt.raw("values")
        if not isinstance(values, list) or not values:
            raise pt.error("values", "allowed: a non-empty list of values")
        _check_one_kind(pt, values)
        pt.finish()
        return {"path": name, "values": values}
    low, high = pt.vector("range", 2)
    if not low < high:
        raise pt.error("range", f"is [{low:g}, {high:g}]: empty; allowed: low < high")
    scale = pt.string("scale", "linear", choices=("linear", "log"))
    if scale == "log" and low <= 0:
        raise pt.error("range", f"starts at {low:g}; allowed: a positive low end on a log scale")
    entry = {"path": name, "range": (low, high), "scale": scale}
    if design in ("grid", "zip"):
        count = pt.integer("count", ge=1, le=MAX_CASES) if pt.has("count") else None
        if count is None:
            raise pt.error("count", "missing; a range on a grid or zip design needs count = <number of values>")
        entry["values"] = list(np.geomspace(low, high, count) if scale == "log" else np.linspace(low, high, count))
    pt.finish()
    return entry


def _check_paths(path: Path, base: Path, params: list[dict]) -> None:
    """Every parameter names a field the study has, tried on the base study before any case runs: the base
    must load as it is (else ``sweep.study`` is no study), each path must name an axis, link or sequence the study
    has (an override would create a new one) and a move index it has, and the base with each path set alone to
    its first value must not be rejected for an unknown field (a value out of range is the case's own error:
    an invalid row)."""
    from ..study import load_study, read_with_base
    try:
        load_study(base)
        document, _ = read_with_base(base, ())
    except InputError as exc:
        raise InputError(str(path), "sweep.study", f"names {base.name}, which is not a study that loads "
                         f"({str(exc)[:300]}); allowed: a study TOML file") from None
    for k, p in enumerate(params):
        problem = _missing_entry(document, p["path"])
        if problem:
            raise InputError(str(path), f"parameters[{k}].path", f"is {p['path']!r}: {problem}")
        value = p["values"][0] if "values" in p else p["range"][0]
        try:
            load_study(base, {p["path"]: value})
        except InputError as exc:
            if exc.file == "overrides" or "unknown field" in str(exc) or "cannot set" in str(exc):
                raise InputError(str(path), f"parameters[{k}].path", f"is {p['path']!r}, which the study {base.name} "
                                 f"does not have ({str(exc)[:300]})") from None


#: study tables whose keys are names the study defines (a path into them must name one it has)
_NAMED = {"axes": "axis", "buses": "DC link", "sequences": "sequence"}


def _missing_entry(document: dict, dotted: str) -> str | None:
    """What the path names that the study does not have (a new axis, link or sequence), or None."""
    parts = dotted.split(".")
    if parts[0] in _NAMED and len(parts) > 1:
        names = document.get(parts[0], {})
        if isinstance(names, dict) and parts[1] not in names:
            return (f"the study has no {_NAMED[parts[0]]} {parts[1]!r}; allowed: "
                    f"{', '.join(map(str, names)) or 'none'}")
    return None


def _design(path: Path, design: str, params: list[dict], samples: int | None, seed: int) -> list[dict]:
    if design == "grid":
        count = math.prod(len(p["values"]) for p in params)      # from the sizes, before anything is built
        if count > MAX_CASES:
            raise InputError(str(path), "parameters", f"give {count:.3g} cases on a grid (the product of "
                             f"{' x '.join(str(len(p['values'])) for p in params)} values); allowed: at most {MAX_CASES}")
        return [dict(zip((p["path"] for p in params), combo))
                for combo in itertools.product(*(p["values"] for p in params))]
    if design == "zip":
        lengths = {len(p["values"]) for p in params}
        if len(lengths) != 1:
            raise InputError(str(path), "parameters", f"a zip design needs lists of one length; they have "
                             f"{sorted(lengths)} values")
        return [dict(zip((p["path"] for p in params), combo)) for combo in zip(*(p["values"] for p in params))]
    from scipy.stats import qmc
    sampler = qmc.Sobol(len(params), seed=seed) if design == "sobol" else qmc.LatinHypercube(len(params), seed=seed)
    unit = sampler.random(samples)
    cases = []
    for row in unit:
        case = {}
        for u, p in zip(row, params):
            if "range" in p:
                low, high = p["range"]
                case[p["path"]] = float(low * (high / low) ** u if p["scale"] == "log" else low + u * (high - low))
            else:                              # a list on a sampled design: one of its values
                case[p["path"]] = p["values"][min(int(u * len(p["values"])), len(p["values"]) - 1)]
        cases.append(case)
    return cases


def _value_kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    return "a string" if isinstance(value, str) else "a table or list"


def _check_one_kind(pt: Table, values: list) -> None:
    """A parameter's values are of one kind (numbers, strings, booleans, or tables/lists): each is a cell of one
    column of the results table."""
    first = _value_kind(values[0])
    for j, value in enumerate(values):
        if _value_kind(value) != first:
            raise pt.error("values", f"[{j}] is {_value_kind(value)} ({short_text(value)}) but values[0] is {first}; "
                           "allowed: values of one kind (they make one column of the results)")
