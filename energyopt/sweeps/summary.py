"""A finished sweep's summary: the best cases per objective, counts by status, the Pareto set, and the figures
(each parameter against cycle energy and peak supply current, the Pareto front)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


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
