"""Study files: robot, axes with their drive trains, motion and simulation settings, read and validated into an
immutable :class:`Study` (docs/study-format.md). This face only re-exports."""

from .core import (Axis, SimulationSettings, Study, bus_membership, data_file_fields, initial_positions, load_study,
                   override_items, portable_document, read_with_base, regeneration_credit_and_voltage,
                   shipped_studies, shipped_study_files, study_from_dict, study_from_document)

__all__ = ["Axis", "SimulationSettings", "Study", "bus_membership", "data_file_fields", "initial_positions",
           "load_study", "override_items", "portable_document", "read_with_base", "regeneration_credit_and_voltage",
           "shipped_studies", "shipped_study_files", "study_from_dict", "study_from_document"]
