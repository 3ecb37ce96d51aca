"""The robot's parameters (seed Appendix C) as one flat float64 vector.

`load_parameters()` reads `parameters.toml` beside this file into a frozen
`RobotParameters`. Its `vector` follows `PARAM_NAMES`, the fixed order that the
generated numba and C code index by (`p[PARAM_INDEX["m2"]]`). Single values can
be replaced (`overrides={"L2": 0.26}`) or multiplied (`scales={"m2": 1.25}`:
mass of link 2 times 1.25); an unknown name is a ParameterError that names it.
"""
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import ParameterError

DEFAULT_FILE = Path(__file__).with_name("parameters.toml")


def _per_joint(*stems):
    return tuple(f"{stem}{j}" for stem in stems for j in (1, 2, 3))


# Appendix C's `parameters` order (1..46, with Kplastic/Kmetal and
# Dplastic/Dmetal written out per joint), then friction 6.1 and 6.2, then g.
# 0-based indices (as in p[i] of the numba and C code):
#   0-2 m1..m3 (kg)            3-5 n1..n3 (1)           6-14 Gx1 Gy1 Gz1 .. Gx3 Gy3 Gz3 (m)
#   15-17 Ixx1..3  18-20 Iyy1..3  21-23 Izz1..3  24-26 Ixy1..3  27-29 Ixz1..3  30-32 Iyz1..3 (kg.m2)
#   33-35 L1..L3 (m)           36-38 Imzz1..3 (kg.m2)   39-41 K1..K3 (N.m/rad)
#   42-44 D1..D3 (N.m.s/rad)   45-47 Ffric1..3 (N.m.s/rad)
#   48-50 a1..a3 (N.m)         51-53 b1..b3, 54-56 c1..c3 (N.m.s/rad)       57 g (m/s2)
PARAM_NAMES = (
    _per_joint("m", "n")
    + tuple(f"G{axis}{j}" for j in (1, 2, 3) for axis in "xyz")
    + _per_joint("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
    + _per_joint("L", "Imzz", "K", "D", "Ffric")
    + _per_joint("a", "b", "c")
    + ("g",)
)
PARAM_INDEX = {name: i for i, name in enumerate(PARAM_NAMES)}
NP = len(PARAM_NAMES)


def _check_names(names, what):
    for name in names:
        if name not in PARAM_INDEX:
            raise ParameterError(
                f"robot parameters: unknown parameter '{name}' in {what}; "
                f"known: {', '.join(PARAM_NAMES)}")


@dataclass(frozen=True)
class RobotParameters:
    """Robot parameters in SI units; `vector` is ordered as PARAM_NAMES."""

    values: dict
    units: dict = field(default_factory=dict)

    def __post_init__(self):
        _check_names(self.values, "values")
        missing = [name for name in PARAM_NAMES if name not in self.values]
        if missing:
            raise ParameterError(f"robot parameters: missing {', '.join(missing)}")

    @property
    def vector(self):
        """Flat float64 array in PARAM_NAMES order (a fresh copy)."""
        return np.array([self.values[name] for name in PARAM_NAMES], dtype=np.float64)

    def __getitem__(self, name):
        _check_names([name], "lookup")
        return self.values[name]

    def with_changes(self, overrides=None, scales=None):
        """A copy with values replaced (`overrides`) and then multiplied (`scales`)."""
        overrides = dict(overrides or {})
        scales = dict(scales or {})
        _check_names(overrides, "overrides")
        _check_names(scales, "scales")
        values = dict(self.values)
        for name, value in overrides.items():
            values[name] = _as_float(value, name)
        for name, factor in scales.items():
            values[name] *= _as_float(factor, name)
        return RobotParameters(values, dict(self.units))


def _as_float(value, name):
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"robot parameters: '{name}' must be a number, got {value!r}") from None


def load_parameters(path=DEFAULT_FILE, overrides=None, scales=None):
    """Read a parameter file (one table per group, `name = {value, unit}`)."""
    path = Path(path)
    with path.open("rb") as f:
        data = tomllib.load(f)
    values, units = {}, {}
    for group, table in data.items():
        for name, entry in table.items():
            if not isinstance(entry, dict) or "value" not in entry or "unit" not in entry:
                raise ParameterError(f"{path}: [{group}] {name} must be {{value = ..., unit = \"...\"}}")
            _check_names([name], f"{path} [{group}]")
            if name in values:
                raise ParameterError(f"{path}: parameter '{name}' given twice")
            values[name] = _as_float(entry["value"], name)
            units[name] = entry["unit"]
    return RobotParameters(values, units).with_changes(overrides, scales)


def default_vector():
    """Appendix C's parameters as a flat vector (PARAM_NAMES order)."""
    return load_parameters().vector
