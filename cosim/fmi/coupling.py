"""Co-Simulation coupling settings: `[simulation] coupling`, a scheme name or a table.

    coupling = "implicit"
    [simulation.coupling]
    scheme = "implicit"          # explicit | implicit
    iteration = "newton"         # fixed-point | newton (implicit only)
    relaxation = 1.0             # fixed-point: next guess = guess + relaxation * (result - guess)
    max_iterations = 10          # then the macro step is halved (or accepted with a warning)
    tolerance = 0.0              # relative residual tolerance (0: the simulation's rtol; atol too)
    extrapolation = "constant"   # constant | linear | quadratic (from past communication points)
    order = ""                   # gauss-seidel | jacobi ("": jacobi if explicit, else gauss-seidel)
    step_control = false         # error estimate, accept/reject with rollback, resize
    min_step = 0.0               # s (0: the FMUs' step / 64)
    max_step = 0.0               # s (0: the FMUs' step x 64)
    outputs = "ends"             # ends | nodes: an FMU with direct feedthrough steps node to
                                 # node (H/4 each) and drives the others with its outputs there
"""
import math
from dataclasses import dataclass, fields

from cosim.errors import DiagramError

SCHEMES = ("explicit", "implicit")
ITERATIONS = ("fixed-point", "newton")
EXTRAPOLATIONS = {"constant": 0, "linear": 1, "quadratic": 2}     # polynomial degree
ORDERS = ("gauss-seidel", "jacobi")
OUTPUTS = ("ends", "nodes")      # where an FMU with direct feedthrough gives its outputs


@dataclass(frozen=True)
class Coupling:
    """How the master couples the Co-Simulation FMUs of a diagram (see the module doc)."""
    scheme: str = "explicit"
    iteration: str = "fixed-point"
    relaxation: float = 1.0
    max_iterations: int = 10
    tolerance: float = 0.0
    extrapolation: str = "constant"
    order: str = ""
    step_control: bool = False
    min_step: float = 0.0
    max_step: float = 0.0
    outputs: str = "ends"

    @property
    def sweep(self):
        """The order of the subsystems in one pass: gauss-seidel or jacobi."""
        if self.order:
            return self.order
        return "jacobi" if self.scheme == "explicit" else "gauss-seidel"


# the numbers' ranges (one rule for file, --coupling and Python alike): (low, high, unit, note)
MAX_ITERATIONS = 1000
MIN_TOLERANCE = 1e-14       # below double precision's resolution a residual never gets there
MIN_STEP = 1e-12            # s: with it a macro step halves at most ~50 times
RANGES = {"relaxation": "a finite number in (0, 2]",
          "max_iterations": f"a whole number from 1 to {MAX_ITERATIONS}",
          "tolerance": f"0 (the simulation's rtol) or a number from {MIN_TOLERANCE:g} to below 1",
          "min_step": f"0 (the FMUs' step / 64) or a finite number >= {MIN_STEP:g} s",
          "max_step": "0 (the FMUs' step x 64) or a finite number > 0 s"}


def _in_range(key, v):
    """True when the number v is allowed for the setting `key` (RANGES)."""
    if not math.isfinite(v):
        return False
    if key == "relaxation":
        return 0 < v <= 2
    if key == "max_iterations":
        return v == int(v) and 1 <= v <= MAX_ITERATIONS
    if key == "tolerance":
        return v == 0 or MIN_TOLERANCE <= v < 1
    if key == "min_step":
        return v == 0 or v >= MIN_STEP
    return v >= 0


_CHOICES = {"scheme": SCHEMES, "iteration": ITERATIONS, "extrapolation": tuple(EXTRAPOLATIONS),
            "order": ORDERS + ("",), "outputs": OUTPUTS}


def parse(value, where=""):
    """A Coupling from a scheme name, a table (dict) or a Coupling; bad input -> DiagramError."""
    if value is None or isinstance(value, Coupling):
        return value
    if isinstance(value, str):
        value = {"scheme": value}
    if not isinstance(value, dict):
        raise DiagramError(f"{where}'coupling' must be a scheme name ({', '.join(SCHEMES)}) or a "
                           f"table, got {value!r}")
    known = {f.name: f for f in fields(Coupling)}
    out = {}
    for key, v in value.items():
        if key not in known:
            raise DiagramError(f"{where}unknown coupling setting '{key}' "
                               f"(known: {', '.join(known)})")
        kind = type(known[key].default)
        if key in _CHOICES:
            if v not in _CHOICES[key]:
                raise DiagramError(f"{where}coupling {key} must be one of "
                                   f"{', '.join(c for c in _CHOICES[key] if c)}, got {v!r}")
        elif kind is bool:
            if not isinstance(v, bool):
                raise DiagramError(f"{where}coupling {key} must be true or false, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not _in_range(key, v):
            raise DiagramError(f"{where}coupling {key} must be {RANGES[key]}, got {v!r}")
        out[key] = kind(v)
    c = Coupling(**out)
    if c.min_step and c.max_step and c.min_step > c.max_step:
        raise DiagramError(f"{where}coupling min_step {c.min_step} s > max_step {c.max_step} s")
    return c
