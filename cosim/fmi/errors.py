"""Errors of the FMU block: one line naming the block, the FMU file and the cause."""
from cosim.errors import CosimError


class FMUError(CosimError):
    """An FMU cannot be loaded, a start value does not fit it, or an FMI call failed."""
