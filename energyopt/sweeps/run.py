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
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ArgumentError, EnergyoptError, InputError
from ..study import Study
from ..stopping import Stopped, signals_deferred, worker_initializer
from .cases import case_ids, finished_case_ids, run_chunk, run_packed_chunk
from .spec import read_sweep, sweep_from_document

if TYPE_CHECKING:
    import pandas

#: cases per chunk: one task of the pool or the cluster, one part file
CHUNK_CASES = 8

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
    with signals_deferred():                    # a stop while the workers are forked waits for the pool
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
