"""Design-phase sweeps: ``energyopt sweep SWEEP.toml`` (docs/sweep.md).

A sweep file names a base study and parameters by their ``--set`` paths, each a list of values, a range with a
count (linear or log) or, for a sampled design, a range to sample; the design is the full grid, the zipped lists
or a space-filling sample (scipy.stats.qmc: Sobol or Latin hypercube, seeded). Each case is the base study with its
values set, run by ``simulate`` (or ``optimise`` with the sweep's options); its row holds its parameters, every
scalar of its summary (units in the column names), the cycle energy and the peak supply current, and its status:
``ok``, ``fault`` (the first fault's axis, cause and time) or ``invalid`` (the input error's message). A case that
fails is a row, never the end of the sweep.

Results are written as they finish, one Parquet file per chunk of cases in ``DIR/parts/`` (written to a temporary
name and renamed, so a part is whole or absent), and merged into ``DIR/results.parquet`` at the end. A case's
identity is a hash of its resolved study document and action, so ``--resume`` recomputes nothing that finished,
and a changed sweep file recomputes only the cases that changed. Chunks run on a local process pool, or with
``--scheduler tcp://HOST:PORT`` on a Dask distributed cluster; the rows are the same whichever runs them.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas

from .._version import __version__
from ..errors import ArgumentError, EnergyoptError, InputError
from ..model.schema import Table, check_depth, read_toml, short_text
from ..study import Study, shipped_study_files
from ..stopping import Stopped, worker_initializer

DESIGNS = ("grid", "zip", "sobol", "lhs")
ACTIONS = ("simulate", "optimise")
MAX_CASES = 1_000_000
#: cases per chunk: one task of the pool or the cluster, one part file
CHUNK_CASES = 8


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
    if not base.is_file() and not Path(study).suffix and study in shipped_study_files():
        base = shipped_study_files()[study]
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
    params = []
    tables = top.list_of_tables("parameters")
    if not tables:
        raise top.error("parameters", "at least one [[parameters]] table is required")
    for k, pt in enumerate(tables):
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
            params.append({"path": name, "values": values})
        else:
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
            params.append(entry)
        pt.finish()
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


# ------------------------------------------------------------------------------------------ one case
def case_ids(sweep: dict) -> list[str]:
    """Each case's identity: a hash of its resolved study document (or its input error), the action, its
    options and energyopt's version. The base study is read once; the ids are kept on the sweep."""
    if "ids" not in sweep:
        import copy

        from ..model.schema import apply_override
        from ..study import override_items, read_with_base
        failure: EnergyoptError | None = None
        base: dict[str, Any] = {}
        try:
            base, _ = read_with_base(sweep["study"], ())
        except EnergyoptError as exc:
            failure = exc
        ids = []
        for case in sweep["cases"]:
            try:
                if failure is not None:
                    raise failure
                document = copy.deepcopy(base)
                for key, text in override_items(case):
                    apply_override(document, key, text)
                resolved = json.dumps(document, sort_keys=True, default=str)
            except EnergyoptError as exc:
                resolved = f"invalid: {exc}"
            text = json.dumps([resolved, sweep["action"], sweep["options"], __version__], sort_keys=True, default=str)
            ids.append(hashlib.sha256(text.encode()).hexdigest()[:20])
        sweep["ids"] = ids
    return sweep["ids"]


def run_case(study_path: str, case: dict, action: str, options: dict) -> dict[str, Any]:
    """One case's row: status, message, fault, and the outputs (every scalar of the summary)."""
    from ..study import load_study
    try:
        study = load_study(study_path, case)
        if action == "simulate":
            from ..sim.simulate import simulate
            return _row(simulate(study))
        from ..optimisers.registry import optimise
        return _row(optimise(study, **options).optimised)
    except EnergyoptError as exc:
        return _invalid(exc)


def _invalid(exc: Exception) -> dict[str, Any]:
    return {"status": "invalid", "message": str(exc)[:2000], "fault_axis": "", "fault_cause": "", "fault_time_s": None}


def _row(result) -> dict[str, Any]:
    from ..optimisers.core import cycle_energy, peak_supply_current
    summary = result.summary()
    row: dict[str, Any] = {"status": "ok", "message": "", "fault_axis": "", "fault_cause": "", "fault_time_s": None}
    if summary["faults"]:
        fault = summary["faults"][0]
        row.update(status="fault", fault_axis=fault["axis"], fault_cause=fault["cause"], fault_time_s=fault["time_s"])
    row.update(_scalars(summary))
    row["cycle_energy_j"] = cycle_energy(summary)
    row["peak_supply_current_a"] = peak_supply_current(result)
    return row


def _simulated_rows(study_path: str, cases: list[dict]) -> list[dict]:
    """Rows of simulate cases: the studies that share a compiled step simulated together (simulate_batch:
    the same numbers as one by one), a group that fails one by one, so each error is its own case's row."""
    from ..sim.simulate import simulate, simulate_batch, step_key
    from ..study import load_study
    rows: list[dict | None] = [None] * len(cases)
    groups: dict[tuple, list[tuple[int, Any]]] = {}
    for k, case in enumerate(cases):
        try:
            study = load_study(study_path, case)
            groups.setdefault(step_key(study), []).append((k, study))
        except EnergyoptError as exc:
            rows[k] = _invalid(exc)
    for members in groups.values():
        try:
            results = simulate_batch([study for _, study in members])
            for (k, _), result in zip(members, results):
                rows[k] = _row(result)
        except EnergyoptError:
            for k, study in members:
                try:
                    rows[k] = _row(simulate(study))
                except EnergyoptError as exc:
                    rows[k] = _invalid(exc)
    return [row for row in rows if row is not None]      # every case has its row (ok, fault or invalid)


def _scalars(summary: dict, prefix: str = "") -> dict[str, float]:
    out = {}
    for key, value in summary.items():
        if key in ("units", "faults", "study"):
            continue
        if isinstance(value, dict):
            out.update(_scalars(value, f"{prefix}{key}."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[f"{prefix}{key}"] = float(value)
    return out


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


def finished_case_ids(out: Path) -> set[str]:
    """The identities of the cases whose rows are in the parts of the sweep in ``out``."""
    import pyarrow.parquet as pq

    done = set()
    for part in sorted((Path(out) / "parts").glob("part-*.parquet")):
        done.update(pq.read_table(part, columns=["case_id"]).column("case_id").to_pylist())
    return done


def run_chunk(study_path: str, chunk: list[tuple[int, str, dict]], action: str, options: dict) -> list[dict]:
    """Rows of a chunk of (index, id, case): run where the pool or the cluster put it."""
    outputs = (_simulated_rows(study_path, [case for _, _, case in chunk]) if action == "simulate"
               else [run_case(study_path, case, action, options) for _, _, case in chunk])
    rows = []
    for (index, cid, case), output in zip(chunk, outputs):
        rows.append({"case": index, "case_id": cid, **{f"parameter.{k}": _cell(v) for k, v in case.items()}, **output})
    return rows


def run_packed_chunk(packed, chunk: list[tuple[int, str, dict]], action: str, options: dict) -> list[dict]:
    """Rows of a chunk run from a packed study (energyopt.shipped: on a cluster's worker, which need not see the
    client's files): the rows the local pool gives, messages naming the client's files."""
    from .packing import unpack

    study = unpack(packed)
    return packed.messages_as_sent(run_chunk(str(study), chunk, action, options), study.parent)


def _cell(value):
    return value if isinstance(value, (int, float, str, bool)) else json.dumps(value)


# ------------------------------------------------------------------------------------------ the sweep
def run_sweep(sweep: dict, out: Path, *, workers: int = 1, scheduler: str | None = None, resume: bool = False,
              progress=None) -> Path:
    """Run the sweep's cases not finished yet into ``out`` (module docstring); returns results.parquet."""
    import pyarrow.parquet as pq

    out = Path(out)
    parts = out / "parts"
    if parts.exists() and any(parts.iterdir()) and not resume:
        raise InputError("out", str(out), "holds results of a sweep already; allowed: {{resume}} to continue it, or "
                         "another {{out}}")
    parts.mkdir(parents=True, exist_ok=True)
    done = finished_case_ids(out)
    todo = [(index, cid, case) for index, (cid, case) in enumerate(zip(case_ids(sweep), sweep["cases"]))
            if cid not in done]
    chunks = [todo[k:k + CHUNK_CASES] for k in range(0, len(todo), CHUNK_CASES)]
    args = (str(sweep["study"]), sweep["action"], sweep["options"])

    def store(rows: list[dict]) -> None:
        name = hashlib.sha256("".join(r["case_id"] for r in rows).encode()).hexdigest()[:16]
        tmp = parts / f".tmp-{name}-{os.getpid()}.parquet"
        try:
            pq.write_table(_table(rows), tmp)
            os.replace(tmp, parts / f"part-{name}.parquet")      # whole or absent, whenever the sweep stops
        finally:
            tmp.unlink(missing_ok=True)
        if progress:
            progress(len(rows))

    if scheduler:
        _run_on_cluster(scheduler, chunks, args, store)
    elif workers > 1 and len(chunks) > 1:
        _run_in_pool(workers, chunks, args, store)
    else:
        for chunk in chunks:
            store(run_chunk(args[0], chunk, args[1], args[2]))
    return merge(sweep, out)


def _run_in_pool(workers: int, chunks: list, args: tuple, store) -> None:
    """The chunks on a local process pool, each finished chunk stored as it arrives. Stopped (SIGINT,
    SIGTERM: :mod:`energyopt.stopping`), the chunks that finished are stored, the running ones abandoned
    (``--resume`` runs them) and the workers ended before the stop goes on. A worker that dies (killed,
    out of memory) ends the sweep with an error; what finished is kept."""
    before = set(multiprocessing.active_children())         # a planning script's own processes stay
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork"),
                               initializer=worker_initializer)
    futures = [pool.submit(run_chunk, args[0], chunk, *args[1:]) for chunk in chunks]
    stored = set()
    try:
        for future in as_completed(futures):
            store(future.result())
            stored.add(future)
    except BrokenProcessPool:
        _abandon(pool, before)
        raise EnergyoptError("a sweep worker process died (killed, or out of memory); the finished cases are kept "
                             "in the parts: run it again with resume (energyopt sweep --resume) to continue") from None
    except BaseException:                           # stopped (SIGINT, SIGTERM) or a failure: keep what finished
        for future in futures:
            if future not in stored and future.done() and not future.cancelled() and future.exception() is None:
                store(future.result())
        _abandon(pool, before)
        raise
    pool.shutdown()


def _abandon(pool: ProcessPoolExecutor, before: set) -> None:
    """Cancel the pool's waiting chunks and end its workers (the running chunks are abandoned)."""
    pool.shutdown(wait=False, cancel_futures=True)
    workers_left = set(multiprocessing.active_children()) - before
    for process in workers_left:
        process.terminate()
    for process in workers_left:
        process.join(5.0)


def _run_on_cluster(scheduler: str, chunks: list, args: tuple, store) -> None:
    """The chunks on a Dask cluster, each sent the packed study (its document and data files by content,
    energyopt.shipped) rather than a path, stored as they finish; stopped, the finished ones are stored and
    the others cancelled."""
    from distributed import Client, as_completed as dask_completed

    from .packing import pack
    packed = pack(args[0])              # the workers need not see this machine's files (energyopt.shipped)
    with Client(scheduler, timeout="20s") as client:
        [sent] = client.scatter([packed], broadcast=False, hash=False)
        futures = [client.submit(run_packed_chunk, sent, chunk, args[1], args[2], pure=False) for chunk in chunks]
        stored = set()
        try:
            for future in dask_completed(futures):
                store(future.result())
                stored.add(future.key)
        except (KeyboardInterrupt, Stopped):
            for future in futures:
                if future.key not in stored and future.status == "finished":
                    store(future.result())
            raise
        finally:
            client.cancel([f for f in futures if f.key not in stored])


def _table(rows: list[dict]):
    """A pyarrow table of rows that need not share their keys (an invalid case has no outputs): every column
    any row has, in the order they first appear, missing cells null."""
    import pyarrow as pa
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    return pa.table({c: [row.get(c) for row in rows] for c in columns})


def merge(sweep: dict, out: Path) -> Path:
    """results.parquet: the rows of the sweep's cases (from the parts, latest part per case), in case order."""
    import pyarrow.parquet as pq

    wanted = {cid: index for index, cid in enumerate(case_ids(sweep))}
    rows = {}
    for part in sorted((out / "parts").glob("part-*.parquet"), key=lambda p: p.stat().st_mtime):
        for row in pq.read_table(part).to_pylist():
            if row["case_id"] in wanted:
                row["case"] = wanted[row["case_id"]]
                rows[row["case_id"]] = row
    ordered = sorted(rows.values(), key=lambda r: r["case"])
    keep = sweep.get("keep")
    if keep:
        fixed = ["case", "case_id", "status", "message", "fault_axis", "fault_cause", "fault_time_s"]
        params = [c for c in ordered[0] if c.startswith("parameter.")] if ordered else []
        ordered = [{k: r.get(k) for k in fixed + params + keep} for r in ordered]
    table = _table(ordered)
    path = out / "results.parquet"
    tmp = out / ".results.parquet.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


# ------------------------------------------------------------------------------------------ the library call
MAX_WORKERS = 1024


def check_run_options(workers: int, scheduler: str | None) -> None:
    """``workers`` and ``scheduler`` within their ranges (ArgumentError naming them)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ArgumentError("workers", f"is {workers!r}; allowed: an integer from 1 to {MAX_WORKERS}")
    if scheduler is not None and (not isinstance(scheduler, str)
                                  or not scheduler.startswith(("tcp://", "tls://", "inproc://"))):
        raise ArgumentError("scheduler", f"is {str(scheduler)[:60]!r}; allowed: a Dask scheduler address, "
                            "tcp://HOST:PORT")
    if scheduler is not None:
        import importlib.util
        if importlib.util.find_spec("distributed") is None:
            raise ArgumentError("scheduler", "needs Dask: pip install 'energyopt[dask]'")


def sweep(spec: str | Path | dict[str, Any], *, workers: int = 1, scheduler: str | None = None, resume: bool = False,
          out: str | Path | None = None, base_dir: str | Path | None = None,
          progress: Any = None) -> "pandas.DataFrame":
    """Run a design sweep and return its rows as a pandas DataFrame (one row per case, in case order; columns as
    in results.parquet, docs/sweep.md).

    Parameters
    ----------
    spec :
        A sweep file, or a sweep document built in code: ``{"sweep": {"study": ..., "action": "simulate"},
        "parameters": [{"path": "bus.extra_capacitance_f", "values": [0.0, 1e-3]}]}``. In a document,
        ``sweep.study`` may be a :class:`~energyopt.study.Study` (written into ``out`` for the workers), a
        shipped study's name or a path relative to ``base_dir``.
    workers :
        Local worker processes (1 to 1024).
    scheduler :
        A Dask scheduler address (``tcp://HOST:PORT``) to run the cases on instead.
    resume :
        Continue the sweep already in ``out``: finished cases are not run again.
    out :
        The folder of the parts and results.parquet (default: a temporary folder, removed after).
    base_dir :
        The folder a document's relative paths start from (default: the current folder).
    progress :
        Called with the number of cases each time some finish.
    """
    import shutil
    import tempfile

    import pandas

    check_run_options(workers, scheduler)
    folder = Path(tempfile.mkdtemp(prefix="energyopt-sweep-")) if out is None else Path(out)
    try:
        plan = _plan(spec, folder, base_dir)
        results = run_sweep(plan, folder, workers=workers, scheduler=scheduler, resume=resume, progress=progress)
        frame = pandas.read_parquet(results)
    finally:
        if out is None:
            shutil.rmtree(folder, ignore_errors=True)
    return frame


def _plan(spec: Any, folder: Path, base_dir: str | Path | None) -> dict[str, Any]:
    """The validated sweep of ``spec`` (a file or a document); a Study in a document written into ``folder``."""
    import copy

    if isinstance(spec, (str, Path)):
        return read_sweep(Path(spec))
    if not isinstance(spec, dict):
        raise TypeError(f"sweep takes a sweep file's path or a sweep document (a dict), got {type(spec).__name__}")
    document = {k: v for k, v in spec.items()}
    table = document.get("sweep")
    if isinstance(table, dict) and isinstance(table.get("study"), Study):
        folder.mkdir(parents=True, exist_ok=True)
        written = table["study"].save(folder / "study.toml")
        document["sweep"] = {**table, "study": str(written)}
    base = Path.cwd() if base_dir is None else Path(base_dir)
    return sweep_from_document(copy.deepcopy(document), base.resolve() / "<sweep>")


# ------------------------------------------------------------------------------------------ the summary
def summarise(sweep: dict, results: Path) -> dict[str, Any]:
    """Best cases per objective (cycle energy, peak supply current), counts by status, the Pareto set of the
    ok cases in (cycle energy, peak supply current)."""
    import pyarrow.parquet as pq
    rows = pq.read_table(results).to_pylist()
    ok = [r for r in rows if r["status"] == "ok"]
    params = [f"parameter.{p}" for p in sweep["parameters"]]
    def pick(r):
        return {"case": r["case"], **{p: r.get(p) for p in params}, "cycle_energy_j": r.get("cycle_energy_j"),
                "peak_supply_current_a": r.get("peak_supply_current_a")}
    out = {"cases": len(rows), "by_status": {s: sum(1 for r in rows if r["status"] == s) for s in ("ok", "fault", "invalid")}}
    if ok:
        out["least_cycle_energy"] = pick(min(ok, key=lambda r: r["cycle_energy_j"]))
        out["least_peak_supply_current"] = pick(min(ok, key=lambda r: r["peak_supply_current_a"]))
        pts = np.array([[r["cycle_energy_j"], r["peak_supply_current_a"]] for r in ok])
        front = [i for i in range(len(ok)) if not np.any(np.all(pts <= pts[i], axis=1) & np.any(pts < pts[i], axis=1))]
        out["pareto"] = [pick(ok[i]) for i in sorted(front, key=lambda i: pts[i, 0])]
    return out


def figures(sweep: dict, results: Path, out: Path) -> list[Path]:
    """sensitivity.png (each parameter against cycle energy and peak supply current) and pareto.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyarrow.parquet as pq
    rows = [r for r in pq.read_table(results).to_pylist() if r["status"] == "ok"]
    if not rows:
        return []
    params = sweep["parameters"]
    fig, axes = plt.subplots(2, len(params), figsize=(3.6 * len(params), 6), squeeze=False)
    for j, p in enumerate(params):
        x = [r[f"parameter.{p}"] for r in rows]
        numeric = all(isinstance(v, (int, float)) for v in x)
        labels = sorted(set(map(str, x)))
        xs = x if numeric else [labels.index(str(v)) for v in x]
        for i, (key, unit) in enumerate((("cycle_energy_j", "cycle energy [J]"), ("peak_supply_current_a",
                                                                                 "peak supply current [A]"))):
            ax = axes[i, j]
            ax.scatter(xs, [r[key] for r in rows], s=10, alpha=0.6)
            ax.set_xlabel(p)
            if not numeric:
                ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize=7)
            if j == 0:
                ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
    fig.suptitle(f"sensitivity: {len(rows)} cases")
    fig.tight_layout()
    paths = [out / "sensitivity.png"]
    fig.savefig(paths[0], dpi=100)
    plt.close(fig)
    s = summarise(sweep, results)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.scatter([r["cycle_energy_j"] for r in rows], [r["peak_supply_current_a"] for r in rows], s=10, alpha=0.5,
               label="cases")
    front = s.get("pareto", [])
    ax.plot([r["cycle_energy_j"] for r in front], [r["peak_supply_current_a"] for r in front], "r-o", ms=4,
            label="Pareto set")
    ax.set(xlabel="cycle energy [J]", ylabel="peak supply current [A]", title="energy against peak supply current")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    paths.append(out / "pareto.png")
    fig.savefig(paths[1], dpi=100)
    plt.close(fig)
    return paths
