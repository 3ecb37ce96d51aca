"""Errors of FMI import and export: one line naming the block or model, the file and the cause."""
from cosim.errors import CosimError


class FMUError(CosimError):
    """An FMU cannot be loaded, a start value does not fit it, or an FMI call failed."""


class ExportError(CosimError):
    """An FMU could not be exported (one line naming the model and the cause)."""
