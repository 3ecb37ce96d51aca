"""The robot's parameters (seed Appendix C) as one flat float64 vector.

`load_parameters()` reads `parameters.toml` beside this file into a frozen
`RobotParameters`. Its `vector` follows `PARAM_NAMES`, the fixed order that the
generated numba and C code index by (`p[PARAM_INDEX["m2"]]`). Single values can
be replaced (`overrides={"L2": 0.26}`) or multiplied (`scales={"m2": 1.25}`:
mass of link 2 times 1.25); an unknown name is an error that names it.
"""
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_FILE = Path(__file__).with_name("parameters.toml")


def _per_joint(*stems):
    return tuple(f"{stem}{j}" for stem in stems for j in (1, 2, 3))


# Appendix C's `parameters` order (1..46, with Kplastic/Kmetal and
# Dplastic/Dmetal written out per joint), then friction 6.1 and 6.2, then g.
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
            raise ValueError(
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
            raise ValueError(f"robot parameters: missing {', '.join(missing)}")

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
        raise ValueError(f"robot parameters: '{name}' must be a number, got {value!r}") from None


def load_parameters(path=DEFAULT_FILE, overrides=None, scales=None):
    """Read a parameter file (one table per group, `name = {value, unit}`)."""
    path = Path(path)
    with path.open("rb") as f:
        data = tomllib.load(f)
    values, units = {}, {}
    for group, table in data.items():
        for name, entry in table.items():
            if not isinstance(entry, dict) or "value" not in entry or "unit" not in entry:
                raise ValueError(f"{path}: [{group}] {name} must be {{value = ..., unit = \"...\"}}")
            _check_names([name], f"{path} [{group}]")
            if name in values:
                raise ValueError(f"{path}: parameter '{name}' given twice")
            values[name] = _as_float(entry["value"], name)
            units[name] = entry["unit"]
    return RobotParameters(values, units).with_changes(overrides, scales)


def default_vector():
    """Appendix C's parameters as a flat vector (PARAM_NAMES order)."""
    return load_parameters().vector
