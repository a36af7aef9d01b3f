"""Study files: robot, axes with their drive trains, motion and simulation settings, read and validated into an
immutable :class:`Study` (docs/study-format.md), one room a concern: the study and its loading (core), its value
types (types), data files and names (files), the parts before the motion (parts) and the motion (motion), the power-saving
modes (standby). This face only re-exports."""

from .core import (Study, bus_membership, extended, initial_positions, load_study, override_items, read_with_base,
                   shipped_studies, shipped_study_files, study_from_dict, study_from_document)
from .files import data_file_fields, portable_document
from .standby import AXIS_MODES, LINK_MODES, Standby
from .types import Axis, SimulationSettings

__all__ = ["AXIS_MODES", "LINK_MODES", "Axis", "Standby", "SimulationSettings", "Study", "bus_membership", "data_file_fields", "extended", "initial_positions",
           "load_study", "override_items", "portable_document", "read_with_base", "shipped_studies",
           "shipped_study_files", "study_from_dict", "study_from_document"]
