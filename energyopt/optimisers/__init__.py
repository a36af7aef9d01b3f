"""Optimisers: one core (core.py: objectives, closed-loop baseline, budgets, the result type), one registry and
dispatcher (registry.py), one module per decision kind (limits, timing, trajectory, sequence, hardware, and the
compositions in cell_motion.py and compose.py).

The planning scripts' entry point is :func:`energyopt.optimise` (registry.optimise), re-exported by the top-level
package; this package's face only names the registry.
"""

from .registry import KINDS

__all__ = ["KINDS"]
