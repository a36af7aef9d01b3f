"""One case of a sweep: its identity (a hash of its resolved study document and action, so a resumed sweep
recomputes nothing that finished and a changed sweep only what changed) and its row: its parameters, every scalar
of its summary (units in the column names), the cycle energy, the peak supply current and its status (ok, fault,
invalid). A case that fails is a row, never the end of the sweep."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import EnergyoptError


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
