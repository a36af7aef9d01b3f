"""Design sweeps (docs/sweep.md). This face only re-exports."""

from .run import (ACTIONS, DESIGNS, MAX_CASES, SWEEP_DEFAULTS, case_ids, check_run_options, figures,
                  finished_case_ids, merge, read_sweep, run_case, run_chunk, run_packed_chunk, run_sweep, summarise,
                  sweep, sweep_from_document)

__all__ = ["ACTIONS", "DESIGNS", "MAX_CASES", "SWEEP_DEFAULTS", "case_ids", "check_run_options", "figures",
           "finished_case_ids", "merge", "read_sweep", "run_case", "run_chunk", "run_packed_chunk", "run_sweep",
           "summarise", "sweep", "sweep_from_document"]
