"""Source blocks: Constant, Step, Ramp, Sine, FromTable (time tables, like From Workspace).
Constant and Step have a `dtype` (blocks/logic.py): float64, float32, int, int8..uint64, bool."""
import dataclasses

import numpy as np
from numba import njit

from cosim.block import Block, Constant as ConstantTime, Kernel, Param
from cosim.errors import ParameterError
from cosim.fmi.cmodel import RealParameter
from cosim_blocks.ccode import fragment, real
from cosim_blocks.logic import DTYPE, typed

UNIT = Param("", kind="str", doc="unit of the output ('' = any)")


def _unit(block):
    return block.unit or None


def _numbers(values, keys):
    """values with scalar true/false of `keys` as 1.0/0.0 for a bool dtype (lists of them
    pass as real parameters already)."""
    if values.get("dtype") != "bool":
        return values
    return values | {k: float(values[k]) for k in keys if isinstance(values.get(k), (bool, np.bool_))}


def _fixed_unless_float(block, parameters):
    """A source's FMU parameters: as they are for a float dtype, fixed for an integer or bool
    one (a tuned value could leave the dtype's whole numbers)."""
    if block.dtype in ("float64", "float32"):
        return parameters
    return tuple(dataclasses.replace(q, tunable=False) for q in parameters)


class Constant(Block):
    """y = value, of data type `dtype` (true/false for bool)."""
    params = {"value": Param(0.0, doc="output value(s)", unit_param="unit"), "unit": UNIT, "dtype": DTYPE}

    def __init__(self, name, **values):
        super().__init__(name, **_numbers(values, ("value",)))

    def setup(self):
        self.y = typed(self.value, self.dtype, f"block '{self.name}' (Constant), parameter 'value'")
        self.add_output("y", self.y.size, _unit(self), dtype=self.dtype)
        self.sample_time = ConstantTime()

    def output(self, t, x, d, u):
        return (self.y,)

    def c_code(self):
        return fragment("constant", "sources.c", dims=(self.y.size,), real_parameters=_fixed_unless_float(
            self, (real(self, "value", self.y),)))


@njit(cache=True)
def _step_out(t, x, d, u, p, y):
    n = y.size
    for i in range(n):
        y[i] = p[1 + i] if t < p[0] else p[1 + n + i]


class Step(Block):
    """y = initial for t < step_time, final from step_time on (s), of data type `dtype`;
    integration stops there."""
    params = {"step_time": Param(0.0, "s", "time of the step"),
              "initial": Param(0.0, doc="value before the step", unit_param="unit"),
              "final": Param(1.0, doc="value from the step on", unit_param="unit"), "unit": UNIT,
              "dtype": DTYPE}

    def __init__(self, name, **values):
        super().__init__(name, **_numbers(values, ("initial", "final")))

    def setup(self):
        where = f"block '{self.name}' (Step), parameter"
        a, b = np.broadcast_arrays(typed(self.initial, self.dtype, f"{where} 'initial'"),
                                   typed(self.final, self.dtype, f"{where} 'final'"))
        self.add_output("y", a.size, _unit(self), dtype=self.dtype)
        self.p = np.concatenate([[self.step_time], a, b]).astype(float)

    def next_time_event(self, t):
        return self.step_time if t < self.step_time else np.inf

    def kernel(self):
        return Kernel(output=_step_out, params=self.p)

    def c_code(self):
        n = self.outputs[0].size
        return fragment("step", "sources.c", "next_event", dims=(n,), real_parameters=_fixed_unless_float(self, (
            real(self, "step_time"), real(self, "initial", self.p[1:1 + n]), real(self, "final", self.p[1 + n:]))))


@njit(cache=True)
def _ramp_out(t, x, d, u, p, y):
    n = y.size
    for i in range(n):
        y[i] = p[1 + n + i] + (p[1 + i] * (t - p[0]) if t > p[0] else 0.0)


class Ramp(Block):
    """y = initial + slope * (t - start_time) after start_time (s)."""
    params = {"slope": Param(1.0, doc="slope (output unit per s)"),
              "start_time": Param(0.0, "s", "time the ramp starts"),
              "initial": Param(0.0, doc="value before the start", unit_param="unit"), "unit": UNIT}

    def setup(self):
        a, b = np.broadcast_arrays(np.atleast_1d(self.slope), np.atleast_1d(self.initial))
        self.add_output("y", a.size, _unit(self))
        self.p = np.concatenate([[self.start_time], a, b]).astype(float)

    def next_time_event(self, t):
        return self.start_time if t < self.start_time else np.inf

    def kernel(self):
        return Kernel(output=_ramp_out, params=self.p)

    def c_code(self):
        n = self.outputs[0].size
        return fragment("ramp", "sources.c", "next_event", dims=(n,), real_parameters=(
            real(self, "slope", self.p[1:1 + n]), real(self, "start_time"), real(self, "initial", self.p[1 + n:])))


@njit(cache=True)
def _sine_out(t, x, d, u, p, y):
    n = y.size
    for i in range(n):
        y[i] = p[3 * n + i] + p[i] * np.sin(2.0 * np.pi * p[n + i] * t + p[2 * n + i])


class Sine(Block):
    """y = bias + amplitude * sin(2 pi frequency t + phase)."""
    params = {"amplitude": Param(1.0), "frequency": Param(1.0, "Hz", min=0.0),
              "phase": Param(0.0, "rad"), "bias": Param(0.0), "unit": UNIT}

    def setup(self):
        arrays = np.broadcast_arrays(*(np.atleast_1d(v) for v in
                                       (self.amplitude, self.frequency, self.phase, self.bias)))
        self.add_output("y", arrays[0].size, _unit(self))
        self.p = np.concatenate(arrays).astype(float)

    def kernel(self):
        return Kernel(output=_sine_out, params=self.p)

    def c_code(self):
        n = self.outputs[0].size
        return fragment("sine", "sources.c", dims=(n,), real_parameters=tuple(
            real(self, key, self.p[k * n:(k + 1) * n]) for k, key in enumerate(("amplitude", "frequency", "phase", "bias"))))


@njit(cache=True)
def table_output(t, x, d, u, p, y):
    """y(t) from a time table p = [m, hold, t_1..t_m, v_11..v_1n, ..., v_m1..v_mn]: linear
    (hold = 0) or zero-order hold (hold = 1) between the m sample times, ends held."""
    m = int(p[0])
    n = y.size
    times = p[2:2 + m]
    if t <= times[0]:
        k, w = 0, 0.0
    elif t >= times[m - 1]:
        k, w = m - 1, 0.0
    else:
        k = np.searchsorted(times, t, side="right") - 1
        w = 0.0 if p[1] > 0 else (t - times[k]) / (times[k + 1] - times[k])
    base = 2 + m
    for i in range(n):
        v0 = p[base + k * n + i]
        y[i] = v0 if w == 0.0 else v0 + w * (p[base + (k + 1) * n + i] - v0)


@njit(cache=True)
def spline_output(t, x, d, u, p, y):
    """y(t) from a cubic spline p = [m, t_1..t_m, c (m-1 segments x 4 powers x n), y_m (n)]:
    segment k gives sum_j c[k, j] (t - t_k)^(3-j); the ends are held."""
    m = int(p[0])
    n = y.size
    times = p[1:1 + m]
    base = 1 + m
    if t >= times[m - 1]:
        last = base + (m - 1) * 4 * n
        for i in range(n):
            y[i] = p[last + i]
        return
    k = 0
    if t > times[0]:
        k = np.searchsorted(times, t, side="right") - 1
    dt = max(t - times[k], 0.0)
    c = base + k * 4 * n
    for i in range(n):
        y[i] = ((p[c + i] * dt + p[c + n + i]) * dt + p[c + 2 * n + i]) * dt + p[c + 3 * n + i]


def spline_params(times, values, clamped=False):
    """Kernel parameters of `spline_output`: a C2 cubic spline through (times, values rows);
    clamped: zero slope at both ends (a move that starts and ends at rest)."""
    from scipy.interpolate import CubicSpline
    values = np.asarray(values, dtype=float).reshape(len(times), -1)
    spline = CubicSpline(times, values, bc_type="clamped" if clamped else "not-a-knot")
    coefficients = np.transpose(spline.c, (1, 0, 2))          # (segments, powers, columns)
    return np.concatenate([[len(times)], times, coefficients.ravel(), values[-1]])


class FromTable(Block):
    """y(t) from a time table: linear, hold (zero order) or cubic-spline interpolation, ends held."""
    params = {"time": Param([0.0, 1.0], "s", "increasing sample times"),
              "values": Param([0.0, 0.0], doc="one row (or value) per sample time"),
              "interpolation": Param("linear", kind="choice", choices=("linear", "hold", "cubic"),
                                     doc="linear, hold (zero order) or cubic spline (not-a-knot)"),
              "unit": UNIT}

    def setup(self):
        times = np.atleast_1d(self.time).astype(float)
        values = np.asarray(self.values, dtype=float)
        values = values.reshape(len(values), -1) if values.ndim else values.reshape(1, 1)
        where = f"block '{self.name}' (FromTable)"
        if values.shape[0] != times.size:
            raise ParameterError(f"{where}: {times.size} times but {values.shape[0]} rows of values")
        if times.size < 1 or np.any(np.diff(times) <= 0):
            raise ParameterError(f"{where}: parameter 'time' must be strictly increasing")
        self.add_output("y", values.shape[1], _unit(self))
        if self.interpolation == "cubic" and times.size >= 2:
            self.p = spline_params(times, values)
        else:
            self.p = np.concatenate([[times.size, 1.0 if self.interpolation == "hold" else 0.0],
                                     times, values.ravel()])
        self._times = times

    def next_time_event(self, t):
        if self.interpolation != "hold":
            return np.inf
        later = self._times[self._times > t + 1e-12]
        return later[0] if later.size else np.inf

    def kernel(self):
        cubic = self.interpolation == "cubic" and self._times.size >= 2
        return Kernel(output=spline_output if cubic else table_output, params=self.p)

    def c_code(self):
        cubic = self.interpolation == "cubic" and self._times.size >= 2
        return table_c_code(self, self.p, cubic, 1 if self.interpolation == "hold" else 0)


def table_c_code(block, p, cubic, hold, doc="", corners=False):
    """The C fragment of a time table with kernel parameters p (of table_output or spline_output);
    corners: time events at its first and last times."""
    m, n = int(p[0]), block.outputs[0].size if len(block.outputs) == 1 else sum(o.size for o in block.outputs)
    times = p[1:1 + m] if cubic else p[2:2 + m]
    time = real(block, "time", times, doc="sample times (s)") if "time" in block.params else \
        RealParameter("time", tuple(times), "s", "sample times")
    if cubic:
        rows = (RealParameter("coefficients", tuple(p[1 + m:-n]), "1", f"cubic spline{doc}: per segment, 4 "
                              "powers (descending) x columns"), RealParameter("last", tuple(p[-n:]), "1", "last row"))
    else:
        rows = (RealParameter("values", tuple(p[2 + m:]), "1", f"table rows{doc} (row-major)"),)
    return fragment("from_table", "sources.c", "next_event", dims=(m, n, 2 if cubic else hold, int(corners)),
                    real_parameters=(time, *rows))
