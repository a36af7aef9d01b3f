"""Design sweeps (docs/sweep.md), one room a concern: the sweep file and its design (spec), one case and its row
(cases), running the cases on a local pool or a Dask cluster into one Parquet table, and the library call (run),
the summary and figures (summary), and a study packed for a cluster that cannot see its files (packing). This face
only re-exports."""

from .cases import case_ids, finished_case_ids, run_case, run_chunk, run_packed_chunk
from .run import CHUNK_CASES, check_run_options, merge, run_sweep, sweep
from .spec import ACTIONS, DESIGNS, MAX_CASES, SWEEP_DEFAULTS, read_sweep, sweep_from_document
from .summary import figures, summarise

__all__ = ["case_ids", "finished_case_ids", "run_case", "run_chunk", "run_packed_chunk", "CHUNK_CASES",
           "check_run_options", "merge", "run_sweep", "sweep", "ACTIONS", "DESIGNS", "MAX_CASES", "SWEEP_DEFAULTS",
           "read_sweep", "sweep_from_document", "figures", "summarise"]
