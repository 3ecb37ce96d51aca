"""Modelica/SI unit strings: parse, compare and convert.

A unit string is a product of factors separated by `.` with at most one `/`,
each factor a symbol with an optional integer exponent: `N.m`, `rad/s`,
`m/s2`, `kg.m2`, `N.m.s/rad`, `1`. Units are compared by dimension and scale:
`rad/s` and `rad` differ in dimension, `deg` and `rad` in scale.
"""
import math
import re
from functools import lru_cache

from .errors import UnitError

# symbol -> (scale to SI, dimension exponents over (m, kg, s, A, K, rad))
_BASE = {
    "1": (1.0, (0, 0, 0, 0, 0, 0)),
    "m": (1.0, (1, 0, 0, 0, 0, 0)),
    "cm": (0.01, (1, 0, 0, 0, 0, 0)),
    "mm": (0.001, (1, 0, 0, 0, 0, 0)),
    "kg": (1.0, (0, 1, 0, 0, 0, 0)),
    "g": (0.001, (0, 1, 0, 0, 0, 0)),
    "s": (1.0, (0, 0, 1, 0, 0, 0)),
    "ms": (0.001, (0, 0, 1, 0, 0, 0)),
    "min": (60.0, (0, 0, 1, 0, 0, 0)),
    "Hz": (1.0, (0, 0, -1, 0, 0, 0)),
    "A": (1.0, (0, 0, 0, 1, 0, 0)),
    "K": (1.0, (0, 0, 0, 0, 1, 0)),
    "rad": (1.0, (0, 0, 0, 0, 0, 1)),
    "deg": (math.pi / 180.0, (0, 0, 0, 0, 0, 1)),
    "rev": (2.0 * math.pi, (0, 0, 0, 0, 0, 1)),
    "rpm": (2.0 * math.pi / 60.0, (0, 0, -1, 0, 0, 1)),
    "N": (1.0, (1, 1, -2, 0, 0, 0)),
    "J": (1.0, (2, 1, -2, 0, 0, 0)),
    "W": (1.0, (2, 1, -3, 0, 0, 0)),
    "V": (1.0, (2, 1, -3, -1, 0, 0)),
    "Ohm": (1.0, (2, 1, -3, -2, 0, 0)),
}

_FACTOR = re.compile(r"^([A-Za-z]+|1)(-?\d+)?$")


@lru_cache(maxsize=None)
def parse(unit):
    """Return (scale, dimension) of a unit string; raise UnitError if it is not one."""
    if not isinstance(unit, str) or not unit.strip():
        raise UnitError(f"'{unit}' is not a unit string")
    text = unit.strip()
    num, _, den = text.partition("/")
    if "/" in den:
        raise UnitError(f"unit '{unit}' has more than one '/'")
    scale, dims = 1.0, [0] * 6
    for part, sign in ((num, 1), (den, -1)):
        if sign < 0 and not den:
            continue
        for factor in part.split("."):
            match = _FACTOR.match(factor)
            if not match or match.group(1) not in _BASE:
                raise UnitError(f"unknown unit '{factor}' in '{unit}'")
            exp = sign * int(match.group(2) or 1)
            base_scale, base_dims = _BASE[match.group(1)]
            scale *= base_scale**exp
            dims = [d + exp * b for d, b in zip(dims, base_dims)]
    return scale, tuple(dims)


def same(a, b):
    """True if two unit strings mean the same (equal dimension and scale)."""
    if a == b:
        return True
    sa, da = parse(a)
    sb, db = parse(b)
    return da == db and math.isclose(sa, sb, rel_tol=1e-12)


def conversion(from_unit, to_unit):
    """Factor f such that value_in_to = f * value_in_from; UnitError if dimensions differ."""
    sf, df = parse(from_unit)
    st, dt = parse(to_unit)
    if df != dt:
        raise UnitError(f"cannot convert '{from_unit}' to '{to_unit}': dimensions differ")
    return sf / st
