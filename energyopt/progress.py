"""Progress of long commands on stderr: a bar with rate and ETA (tqdm) when stderr is a terminal, one plain
line per step otherwise (logs, CI), nothing with ``--quiet``."""

from __future__ import annotations

import sys


class Progress:
    """``step(label, detail)`` after each unit of work; ``total`` units if known (else the bar counts up)."""

    def __init__(self, total: int | None, unit: str, quiet: bool = False, stream=None):
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.bar = None
        if not quiet and hasattr(self.stream, "isatty") and self.stream.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit=unit, file=self.stream, dynamic_ncols=True, leave=True)

    def step(self, label: str, detail: str = "", to: int | None = None) -> None:
        """Advance by one step labelled ``label`` (or to step ``to``), with ``detail`` beside it."""
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.set_description(label, refresh=False)
            if detail:
                self.bar.set_postfix_str(detail, refresh=False)
            self.bar.update((to - self.bar.n) if to is not None else 1)
        else:
            print(f"  {label}" + (f": {detail}" if detail else ""), file=self.stream, flush=True)

    def close(self) -> None:
        """End the progress display."""
        if self.bar is not None:
            self.bar.close()


def optimiser_progress(total: int | None, quiet: bool = False, stream=None):
    """The callback every optimiser takes: (generation or label, best objective, candidates, elapsed [s])."""
    progress = Progress(total, "generation", quiet, stream)

    def report(generation, best, evaluations, elapsed):
        label = f"generation {generation:3d}" if isinstance(generation, int) else str(generation)
        detail = f"best objective {best:.5f} after {evaluations} candidates, {elapsed:.1f} s"
        progress.step(label, detail, to=generation if isinstance(generation, int) and progress.bar is not None
                      and progress.bar.total else None)
    report.close = progress.close
    return report
