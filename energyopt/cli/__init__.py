"""The command line (``energyopt COMMAND``): a thin layer over the library API. This face only re-exports."""

from .main import FLAGS, main

__all__ = ["FLAGS", "main"]
