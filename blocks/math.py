"""Algebraic blocks: Gain, Sum, Product, Saturation, Mux, Demux, Function."""
import importlib

import numpy as np
from numba import njit

from cosim.block import Block, Kernel, Param, per_element, width
from cosim import registry
from cosim.diagram import NAME
from cosim.errors import CosimError, DiagramError, ParameterError
from cosim_blocks.ccode import fragment, real

UNIT = Param("", kind="str", doc="unit of the ports ('' = any)")


@njit(cache=True)
def _gain_out(t, x, d, u, p, y):
    # p = [rows, cols, K row-major]; scalar gain: rows = 0, p[2] = k
    rows = int(p[0])
    if rows == 0:
        for i in range(y.size):
            y[i] = p[2] * u[i]
        return
    cols = int(p[1])
    if cols == 0:              # elementwise vector gain
        for i in range(y.size):
            y[i] = p[2 + i] * u[i]
        return
    for i in range(rows):
        acc = 0.0
        for j in range(cols):
            acc += p[2 + i * cols + j] * u[j]
        y[i] = acc


@njit(cache=True)
def _gain_jac(t, x, d, u, p, A):
    rows = int(p[0])
    if rows == 0 or int(p[1]) == 0:
        for i in range(A.shape[0]):
            A[i, i] = p[2] if rows == 0 else p[2 + i]
        return
    cols = int(p[1])
    for i in range(rows):
        for j in range(cols):
            A[i, j] = p[2 + i * cols + j]


class Gain(Block):
    """y = k u: k a scalar (n inputs), a vector (elementwise) or a matrix (rows x cols)."""
    params = {"k": Param(1.0, doc="gain: number, vector or matrix (list of rows)"),
              "n": Param(1, kind="int", min=1, doc="width when k is a scalar"),
              "input_unit": UNIT, "output_unit": UNIT}

    def setup(self):
        k = np.asarray(self.k, dtype=float)
        if k.ndim == 0:
            n_in = n_out = self.n
            self.p = np.array([0.0, 0.0, float(k)])
        elif k.ndim == 1:
            n_in = n_out = k.size
            self.p = np.concatenate([[1.0, 0.0], k])
        else:
            n_out, n_in = k.shape
            self.p = np.concatenate([[n_out, n_in], k.ravel()])
        self.add_input("u", n_in, self.input_unit or None)
        self.add_output("y", n_out, self.output_unit or None)

    def kernel(self):
        return Kernel(output=_gain_out, params=self.p, jacobian=_gain_jac)

    def c_code(self):
        rows, cols = int(self.p[0]), int(self.p[1])
        kind = 0 if rows == 0 else (1 if cols == 0 else 2)
        n_out = self.outputs[0].size
        return fragment("gain", "math.c", "jacobian", dims=(kind, n_out, cols if kind == 2 else n_out),
                        real_parameters=(real(self, "k", self.p[2:], doc="gain (a matrix row-major)"),))


@njit(cache=True)
def _sum_out(t, x, d, u, p, y):
    n = y.size
    for i in range(n):
        acc = 0.0
        for j in range(p.size):
            acc += p[j] * u[j * n + i]
        y[i] = acc


@njit(cache=True)
def _sum_jac(t, x, d, u, p, A):
    n = A.shape[0]
    for i in range(n):
        for j in range(p.size):
            A[i, j * n + i] = p[j]


class Sum(Block):
    """y = sum of the inputs u1, u2, ... with the signs of `signs` (e.g. "+-")."""
    params = {"signs": Param("++", kind="str", doc="one + or - per input"),
              "n": Param(1, kind="int", min=1, doc="width of every port"), "unit": UNIT}

    def setup(self):
        if not self.signs or set(self.signs) - {"+", "-"}:
            raise ParameterError(f"block '{self.name}' (Sum), parameter 'signs': use only + and -, "
                                 f"got {self.signs!r}")
        for i in range(len(self.signs)):
            self.add_input(f"u{i + 1}", self.n, self.unit or None)
        self.add_output("y", self.n, self.unit or None)
        self.p = np.array([1.0 if s == "+" else -1.0 for s in self.signs])

    def kernel(self):
        return Kernel(output=_sum_out, params=self.p, jacobian=_sum_jac)

    def c_code(self):
        return fragment("sum", "math.c", "jacobian", dims=(self.n, self.p.size, *map(int, self.p)))


@njit(cache=True, error_model="numpy")      # u / 0 gives inf (reported as not finite), no raise
def _product_out(t, x, d, u, p, y):
    n = y.size
    for i in range(n):
        acc = 1.0
        for j in range(p.size):
            acc = acc * u[j * n + i] if p[j] > 0 else acc / u[j * n + i]
        y[i] = acc


@njit(cache=True, error_model="numpy")
def _product_jac(t, x, d, u, p, A):
    n = A.shape[0]
    for i in range(n):
        for j in range(p.size):
            acc = 1.0              # the other factors
            for k in range(p.size):
                if k != j:
                    acc = acc * u[k * n + i] if p[k] > 0 else acc / u[k * n + i]
            v = u[j * n + i]
            A[i, j * n + i] = acc if p[j] > 0 else -acc / (v * v)


class Product(Block):
    """Elementwise y = u1 * u2 ... ; `ops` gives * or / per input (e.g. "*/")."""
    params = {"ops": Param("**", kind="str", doc="one * or / per input"),
              "n": Param(1, kind="int", min=1)}

    def setup(self):
        if not self.ops or set(self.ops) - {"*", "/"}:
            raise ParameterError(f"block '{self.name}' (Product), parameter 'ops': use only * and /, "
                                 f"got {self.ops!r}")
        for i in range(len(self.ops)):
            self.add_input(f"u{i + 1}", self.n)
        self.add_output("y", self.n)
        self.p = np.array([1.0 if s == "*" else -1.0 for s in self.ops])

    def kernel(self):
        return Kernel(output=_product_out, params=self.p, jacobian=_product_jac)

    def c_code(self):
        return fragment("product", "math.c", dims=(self.n, self.p.size, *map(int, self.p)))


@njit(cache=True)
def clip_into(v, limits, y):
    """y = min(max(v, lower), upper) per element; limits = [lower (n), upper (n)]."""
    n = v.size
    for i in range(n):
        y[i] = min(max(v[i], limits[i]), limits[n + i])


@njit(cache=True)
def limit_crossings(v, limits, z):
    """z = [v - lower, v - upper]: zero where v reaches a limit; limits as clip_into."""
    n = v.size
    for i in range(n):
        z[i] = v[i] - limits[i]
        z[n + i] = v[i] - limits[n + i]


@njit(cache=True)
def clip_slope(v, limits, A, r0, c0):
    """A[r0 + i, c0 + i] = d clip(v)_i / d v_i: 1 between the limits, 0 beyond them."""
    n = v.size
    for i in range(n):
        A[r0 + i, c0 + i] = 1.0 if limits[i] <= v[i] <= limits[n + i] else 0.0


@njit(cache=True)
def _sat_jac(t, x, d, u, p, A):
    clip_slope(u, p, A, 0, 0)


@njit(cache=True)
def _sat_out(t, x, d, u, p, y):
    clip_into(u, p, y)


@njit(cache=True)
def _sat_zc(t, x, d, u, p, z):
    limit_crossings(u, p, z)


class Saturation(Block):
    """y = min(max(u, lower), upper); zero crossings locate the corners."""
    params = {"lower": Param(-1.0), "upper": Param(1.0),
              "n": Param(1, kind="int", min=1), "unit": UNIT}

    def setup(self):
        lo, hi = per_element(self, self.n, "lower", "upper")
        if np.any(lo > hi):
            raise ParameterError(f"block '{self.name}' (Saturation): lower > upper")
        self.add_input("u", self.n, self.unit or None)
        self.add_output("y", self.n, self.unit or None)
        self.n_zero_crossings = 2 * self.n
        self.p = np.concatenate([lo, hi])

    def kernel(self):
        return Kernel(output=_sat_out, zero_crossings=_sat_zc, params=self.p, jacobian=_sat_jac)

    def c_code(self):
        n = self.n
        return fragment("saturation", "math.c", "zero_crossings", "jacobian", dims=(n,), n_zero_crossings=2 * n,
                        real_parameters=(real(self, "lower", self.p[:n]), real(self, "upper", self.p[n:])))


@njit(cache=True)
def _copy_out(t, x, d, u, p, y):
    for i in range(y.size):
        y[i] = u[i]


@njit(cache=True)
def _copy_jac(t, x, d, u, p, A):
    for i in range(A.shape[0]):
        A[i, i] = 1.0


class Mux(Block):
    """y = [u1, u2, ...] concatenated; `sizes` gives each input's width."""
    params = {"sizes": Param([1, 1], doc="width of each input"), "unit": UNIT}

    def setup(self):
        for i, s in enumerate(np.atleast_1d(self.sizes)):
            self.add_input(f"u{i + 1}", s, self.unit or None)      # checks each width
        self.add_output("y", sum(p.size for p in self.inputs), self.unit or None)

    def kernel(self):
        return Kernel(output=_copy_out, jacobian=_copy_jac)

    def c_code(self):
        return fragment("copy", "math.c", "jacobian", dims=(self.outputs[0].size,))


class Demux(Block):
    """[y1, y2, ...] = u split into parts of widths `sizes`."""
    params = {"sizes": Param([1, 1], doc="width of each output"), "unit": UNIT}

    def setup(self):
        sizes = [width(s, self, "sizes") for s in np.atleast_1d(self.sizes)]
        self.add_input("u", sum(sizes), self.unit or None)
        for i, s in enumerate(sizes):
            self.add_output(f"y{i + 1}", s, self.unit or None)

    def kernel(self):
        return Kernel(output=_copy_out, jacobian=_copy_jac)

    def c_code(self):
        return fragment("copy", "math.c", "jacobian", dims=(self.inputs[0].size,))


class Function(Block):
    """A user's Python callable f(t, *inputs) -> tuple of outputs, with declared ports.

    `function` is an import path 'package.module:name' (never code in the file) into a
    module the user allows, as for block types (see cosim.registry);
    `inputs` / `outputs` map port names to widths; all outputs feed through.
    """
    params = {"function": Param("", kind="any", doc="import path package.module:callable (or a callable from Python)"),
              "inputs": Param({"u": 1}, kind="any", doc="input name -> width"),
              "outputs": Param({"y": 1}, kind="any", doc="output name -> width")}

    def setup(self):
        where = f"block '{self.name}' (Function), parameter 'function'"
        self.fn = self.function if callable(self.function) else _import(self.function, where)
        ins, outs = dict(self.param_values["inputs"]), dict(self.param_values["outputs"])
        self.inputs, self.outputs = [], []     # the parameters of these names shadowed the port lists
        for name in list(ins) + list(outs):
            if not NAME.match(name):
                raise ParameterError(f"block '{self.name}' (Function): port name {name[:40]!r} "
                                     f"(a letter or '_', then letters, digits or '_')")
        for name, size in ins.items():
            self.add_input(name, size)
        for name, size in outs.items():
            self.add_output(name, size)

    def output(self, t, x, d, u):
        where = f"block '{self.name}' (Function) at t = {t:.6g} s"
        try:
            y = self.fn(t, *u)
        except (Exception, SystemExit) as exc:      # the user's code: any error, even sys.exit
            raise CosimError(f"{where}: the callable raised {type(exc).__name__}: "
                                  f"{_one_line(exc)}") from None
        if not isinstance(y, tuple):
            y = (y,)
        if len(y) != len(self.outputs):
            raise CosimError(f"{where}: the callable returned {len(y)} value(s) for "
                                  f"{len(self.outputs)} output(s)")
        out = []
        for value, port in zip(y, self.outputs):
            try:
                arr = np.atleast_1d(np.asarray(value, dtype=float))
            except (TypeError, ValueError):
                arr = None
            if arr is None or arr.ndim != 1 or arr.size != port.size:
                got = (f"{type(value).__name__}" if arr is None
                       else f"shape {arr.shape}")
                raise CosimError(f"{where}: output '{port.name}' needs {port.size} number(s), "
                                      f"the callable returned {got}")
            out.append(arr)
        return tuple(out)


def _one_line(exc):
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:200] + "..."


def _import(path, where):
    try:
        module_name, attr = registry.check_import(path, where)
    except DiagramError as exc:
        raise ParameterError(str(exc)) from None
    try:
        fn = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ParameterError(f"{where}: cannot import {path!r} ({exc})") from None
    if not callable(fn):
        raise ParameterError(f"{where}: {path!r} is not callable")
    return fn
