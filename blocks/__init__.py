"""The shipped blocks, importable from this one place:

    from cosim_blocks import Step, Gain, PID, TransferFunction, FlexibleRobot

Every name `cosim blocks` lists (the generic blocks, the robot's, FMU and HIL) is here; each
is imported on first use, so the robot's numba kernels load only when asked for.
"""
import importlib

from cosim.registry import BUILTIN

__all__ = list(BUILTIN)


def __getattr__(name):
    target = BUILTIN.get(name)
    if target is None:
        raise AttributeError(f"module 'cosim_blocks' has no block '{name}' (see `cosim blocks`)")
    module, _, attr = target.partition(":")
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(BUILTIN))
