"""The specifications of tune, linearize and identify, checked before any search or simulation
starts (one rule for all: every number finite and within its range, named by its option)."""
import math
import numbers

import numpy as np

from cosim.errors import CosimError

MAX_EVALUATIONS = 10_000       # rounds of a tune search (each a simulation or a sweep)
MAX_SEARCH_STEP = 5.0          # the search's first step, natural-log units (a factor 150)
MIN_SEARCH_STEP = 1e-3         # ... and at least this (a factor 1.001: below, no figure moves)


def number(value, option, low=0.0, high=math.inf, closed=False):
    """value as a float, or CosimError naming option unless it is a finite number above low
    (at low too when closed) and at most high."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
            or not (value >= low if closed else value > low) or value > high:
        bounds = f"{'>=' if closed else '>'} {low:g}" + (f" and <= {high:g}" if high < math.inf else "")
        raise CosimError(f"{option} must be a finite number {bounds}, got {value!r}")
    return float(value)


def whole(value, option, low=1, high=None):
    """value as an int, or CosimError unless it is a whole number from low to high."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low \
            or (high is not None and value > high):
        raise CosimError(f"{option} must be a whole number from {low}" +
                         (f" to {high}" if high is not None else " up") + f", got {value!r}")
    return int(value)


def tuning(requirements, evaluations, step):
    """CosimError unless a tune specification can be searched: limits (percent) finite and
    > 0, aim in (0, 1], a torque limit finite and > 0, 0 (no search: the start values are
    validated as they are) to MAX_EVALUATIONS rounds, a first step in [MIN_SEARCH_STEP,
    MAX_SEARCH_STEP]."""
    number(requirements.overshoot, "tune --overshoot")
    number(requirements.stationary_error, "tune --stationary-error")
    number(requirements.aim, "tune --aim", high=1.0)
    if requirements.torque_limit is not None:
        number(requirements.torque_limit, "tune torque_limit")
    whole(evaluations, "tune --evaluations", 0, MAX_EVALUATIONS)
    number(step, "tune --step", low=MIN_SEARCH_STEP, high=MAX_SEARCH_STEP, closed=True)


def distinct(items, option):
    """CosimError when a signal or parameter is given twice to the option (a repeated --input
    was a second, identical input column; a repeated --param a second search dimension)."""
    for k, item in enumerate(items):
        if item in items[:k]:
            raise CosimError(f"{option} {item}: given twice")


def start_values(values, params, where):
    """CosimError unless every start value of the tuned parameters is a finite number >= 0
    (the search runs on their logarithms); values: rows elements, columns params."""
    for k, path in enumerate(params):
        column = np.asarray(values)[:, k]
        bad = [v for v in column if not (np.isfinite(v) and v >= 0)]
        if bad:
            raise CosimError(f"{where}: tune {path}: start value {bad[0]:g} is not a finite number "
                             f">= 0 (the search runs on logarithms)")


def numeric(diagram, params):
    """CosimError unless every tuned parameter path of the loaded diagram holds a number or a
    vector of numbers."""
    from cosim.sweeps.space import value_of
    for path in params:
        value = value_of(diagram, path)
        items = value if isinstance(value, list) else [value]
        if not items or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in items):
            raise CosimError(f"{diagram.source}: tune {path}: {str(value)[:40]!r} is not a number or "
                             f"a vector of numbers")
