"""``energyopt identify``: a study calibrated to a machine from its logs (docs/identify.md), one room a concern:
logs (read and check the logs), signals (velocity and acceleration from the filtered positions), model (the
measurement equation), fit (base parameters and the physically consistent fit), losses (the loss chain from the
links' DC side), excitation (moves that make the parameters identifiable), guard (what the logs could not tell
apart, and the calibration against the study on held-out logs) and calibration (runs them, the calibrated
document). This face only re-exports."""

from .calibration import (MECHANICAL, WHAT, AxisFigures, Identification, calibrated_document, identify,
                          parse_what)
from .guard import Guard, GuardRow
from .logs import Log, read_column_map, read_log

__all__ = ["MECHANICAL", "WHAT", "AxisFigures", "Guard", "GuardRow", "Identification", "Log", "calibrated_document",
           "identify", "parse_what", "read_column_map", "read_log"]
