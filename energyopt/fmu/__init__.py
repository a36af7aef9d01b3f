"""``energyopt export-fmu``: a study's drive twin as an FMI co-simulation unit for virtual-commissioning tools
(docs/fmu.md): interface (its variables and modelDescription.xml), source (its C: the closed-loop step's
kernels and the FMI layer, fmi2.c) and export (compile and pack). This face only re-exports."""

from .export import ExportedFmu, export_fmu
from .interface import Variable

__all__ = ["ExportedFmu", "Variable", "export_fmu"]
