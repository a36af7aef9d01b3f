"""``energyopt identify``: a study calibrated to a machine from its logs (docs/identify.md), one room a concern:
logs (read and check the logs), model (the measurement equation), fit (base parameters and the physically
consistent fit), losses (the loss chain from the links' DC side), excitation (moves that make the parameters
identifiable) and calibration (runs them, judges the result on held-out logs, the calibrated document). This
face only re-exports."""

from .calibration import (MECHANICAL, WHAT, AxisFigures, Identification, calibrated_document, identify,
                          parse_what)

__all__ = ["MECHANICAL", "WHAT", "AxisFigures", "Identification", "calibrated_document", "identify", "parse_what"]
