"""Continuous blocks: Integrator, StateSpace, TransferFunction, Derivative, PID."""
import numpy as np
from numba import njit

from cosim_blocks.math import clip_into, clip_slope, limit_crossings
from cosim import units
from cosim.block import Block, Kernel, Param, per_element
from cosim.errors import ParameterError
from cosim_blocks.ccode import choice, fragment, real

UNIT = Param("", kind="str", doc="unit of the input ('' = any)")
OUTPUT_UNIT = Param("", kind="str", doc="unit of the output ('' = any)")


@njit(cache=True)
def _int_der(t, x, d, u, p, dx):
    n = x.size
    for i in range(n):
        lo, hi = p[i], p[n + i]
        if (x[i] >= hi and u[i] > 0.0) or (x[i] <= lo and u[i] < 0.0):
            dx[i] = 0.0
        else:
            dx[i] = u[i]


@njit(cache=True)
def _int_out(t, x, d, u, p, y):
    clip_into(x, p, y)


@njit(cache=True)
def _int_zc(t, x, d, u, p, z):
    limit_crossings(x, p, z)


@njit(cache=True)
def _int_jac(t, x, d, u, p, A):
    n = x.size
    clip_slope(x, p, A, 0, 0)
    for i in range(n):
        lo, hi = p[i], p[n + i]
        if not ((x[i] >= hi and u[i] > 0.0) or (x[i] <= lo and u[i] < 0.0)):
            A[n + i, n + i] = 1.0


class Integrator(Block):
    """y = x, dx/dt = u, with optional limits lower <= x <= upper (held at a limit)."""
    params = {"x0": Param(0.0, doc="initial state(s)"),
              "lower": Param(-np.inf), "upper": Param(np.inf),
              "unit": OUTPUT_UNIT, "input_unit": UNIT}

    def setup(self):
        x0 = np.atleast_1d(self.x0).astype(float)
        n = x0.size
        if self.unit and self.input_unit and units.parse(self.unit)[1] != tuple(
                a + b for a, b in zip(units.parse(self.input_unit)[1], units.parse("s")[1])):
            raise ParameterError(f"block '{self.name}' (Integrator): the output unit "
                                 f"'{self.unit}' is not the input unit '{self.input_unit}' times s")
        lo, hi = per_element(self, n, "lower", "upper")
        if np.any(lo > hi) or np.any(x0 < lo) or np.any(x0 > hi):
            raise ParameterError(f"block '{self.name}' (Integrator): need lower <= x0 <= upper")
        self.add_input("u", n, self.input_unit or None)
        self.add_output("y", n, self.unit or None, feedthrough=False)
        self.add_states(n, x0)
        self.limited = bool(np.any(np.isfinite(lo)) or np.any(np.isfinite(hi)))
        self.n_zero_crossings = 2 * n if self.limited else 0
        self.p = np.concatenate([lo, hi])

    def on_event(self, t, x, d, u):
        n = x.size
        return np.clip(x, self.p[:n], self.p[n:]), d

    def kernel(self):
        return Kernel(output=_int_out, derivative=_int_der, params=self.p, jacobian=_int_jac,
                      zero_crossings=_int_zc if self.limited else None)

    def c_code(self):
        n = self.n_states
        return fragment("integrator", "continuous.c", "derivatives", "initial", "jacobian",
                        *(("zero_crossings", "event") if self.limited else ()),
                        dims=(n, int(self.limited)), state_names=tuple(self.state_names),
                        n_zero_crossings=self.n_zero_crossings,
                        real_parameters=(real(self, "x0", self.x0), real(self, "lower", self.p[:n]),
                                         real(self, "upper", self.p[n:])))


@njit(cache=True)
def _ss_der(t, x, d, u, p, dx):
    # p = [n, m, q, A (n*n), B (n*m), C (q*n), D (q*m)]
    n, m = int(p[0]), int(p[1])
    a, b = 3, 3 + n * n
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += p[a + i * n + j] * x[j]
        for j in range(m):
            acc += p[b + i * m + j] * u[j]
        dx[i] = acc


@njit(cache=True)
def _ss_out(t, x, d, u, p, y):
    n, m, q = int(p[0]), int(p[1]), int(p[2])
    c = 3 + n * n + n * m
    dd = c + q * n
    for i in range(q):
        acc = 0.0
        for j in range(n):
            acc += p[c + i * n + j] * x[j]
        for j in range(m):
            acc += p[dd + i * m + j] * u[j]
        y[i] = acc


@njit(cache=True)
def _ss_jac(t, x, d, u, p, A):
    # rows [y(q), dx(n)], columns [x(n), u(m)]: [[C, D], [A, B]]
    n, m, q = int(p[0]), int(p[1]), int(p[2])
    a, b, c = 3, 3 + n * n, 3 + n * n + n * m
    dd = c + q * n
    for i in range(q):
        for j in range(n):
            A[i, j] = p[c + i * n + j]
        for j in range(m):
            A[i, n + j] = p[dd + i * m + j]
    for i in range(n):
        for j in range(n):
            A[q + i, j] = p[a + i * n + j]
        for j in range(m):
            A[q + i, n + j] = p[b + i * m + j]


def _matrix(value, rows, cols, name, where):
    a = np.asarray(value, dtype=float)
    if a.size == 0:
        return np.zeros((rows, cols))
    a = a.reshape(rows, cols) if a.ndim < 2 and a.size == rows * cols else a
    if a.shape != (rows, cols):
        raise ParameterError(f"{where}: '{name}' must be {rows}x{cols}, got shape {a.shape}")
    return a


class StateSpace(Block):
    """dx/dt = A x + B u, y = C x + D u (D = 0: no direct feedthrough)."""
    params = {"A": Param([[0.0]]), "B": Param([[1.0]]), "C": Param([[1.0]]), "D": Param([[0.0]]),
              "x0": Param([], doc="initial state (default zeros)"),
              "input_unit": UNIT, "output_unit": OUTPUT_UNIT}

    def setup(self):
        where = f"block '{self.name}' ({self.type_name()})"
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0]
        if A.shape != (n, n):
            raise ParameterError(f"{where}: 'A' must be square, got shape {A.shape}")
        B = np.asarray(self.B, dtype=float).reshape(n, -1) if n else np.zeros((0, 1))
        m = B.shape[1]
        C = np.atleast_2d(np.asarray(self.C, dtype=float))
        q = C.shape[0] if C.size else np.atleast_2d(np.asarray(self.D, dtype=float)).shape[0]
        C = _matrix(C, q, n, "C", where)
        D = _matrix(self.D, q, m, "D", where)
        x0 = np.atleast_1d(self.x0).astype(float)
        self.matrices = (A, B, C, D)
        self.add_input("u", m, self.input_unit or None)
        self.add_output("y", q, self.output_unit or None, feedthrough=bool(np.any(D != 0)))
        self.add_states(n, x0 if x0.size else np.zeros(n))
        self.p = np.concatenate([[n, m, q], A.ravel(), B.ravel(), C.ravel(), D.ravel()])

    def kernel(self):
        return Kernel(output=_ss_out, derivative=_ss_der, params=self.p, jacobian=_ss_jac)

    def c_code(self):
        A, B, C, D = self.matrices
        doc = "(row-major)"
        return fragment("state_space", "continuous.c", "derivatives", "initial", "jacobian",
                        dims=(A.shape[0], B.shape[1], C.shape[0]), state_names=tuple(self.state_names),
                        real_parameters=tuple(real(self, key, m, doc=f"matrix {key} {doc}")
                                              for key, m in zip("ABCD", self.matrices))
                        + (real(self, "x0", self.x0),))


class TransferFunction(StateSpace):
    """y = num(s)/den(s) u (SISO, proper), coefficients in descending powers of s.

    From Python, `sys` takes a SISO `control.TransferFunction` (or any LTI object of
    python-control) instead: `TransferFunction("plant", sys=control.tf([1], [1, 1]))`.
    """
    params = {"num": Param([1.0]), "den": Param([1.0, 1.0]),
              "sys": Param(None, kind="any", doc="a SISO control.TransferFunction (from Python)"),
              "input_unit": UNIT, "output_unit": OUTPUT_UNIT}

    def __init__(self, name, sys=None, **values):
        super().__init__(name, sys=sys, **values)

    def setup(self):
        from scipy import signal
        where = f"block '{self.name}' (TransferFunction)"
        if self.sys is not None:
            self.num, self.den = _coefficients(self.sys, where)
        num, den = np.atleast_1d(self.num).astype(float), np.atleast_1d(self.den).astype(float)
        if den.size == 0 or den[0] == 0 or np.trim_zeros(num, "f").size > den.size:
            raise ParameterError(f"{where}: needs a proper transfer function with den[0] != 0")
        num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)   # scipy warns on 0 leads
        A, B, C, D = signal.tf2ss(num, den)
        self.A, self.B, self.C, self.D, self.x0 = A, B, C, D, []
        super().setup()

    def c_code(self):
        num = np.atleast_1d(self.num).astype(float)
        den = np.atleast_1d(self.den).astype(float)
        num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
        num = np.concatenate([np.zeros(den.size - num.size), num])
        return fragment("transfer_function", "continuous.c", "derivatives", "initial", "jacobian",
                        dims=(den.size,),
                        state_names=tuple(self.state_names),
                        real_parameters=(real(self, "num", num, doc="numerator, descending powers of s, "
                                              "padded in front to the length of den"), real(self, "den", den)))

    @classmethod
    def from_control(cls, name, tf, **values):
        """A TransferFunction block from a SISO `control.TransferFunction`."""
        return cls(name, sys=tf, **values)


def _coefficients(sys, where):
    """(num, den) of a SISO python-control system (a state-space one is converted)."""
    if not hasattr(sys, "num"):
        try:
            import control
            sys = control.ss2tf(sys)
        except Exception:
            raise ParameterError(f"{where}, parameter 'sys': not a python-control system, "
                                 f"got {type(sys).__name__}") from None
    if getattr(sys, "ninputs", 1) != 1 or getattr(sys, "noutputs", 1) != 1:
        raise ParameterError(f"{where}, parameter 'sys': needs a SISO system, got "
                             f"{sys.noutputs} outputs x {sys.ninputs} inputs")
    if getattr(sys, "dt", 0) not in (0, None):
        raise ParameterError(f"{where}, parameter 'sys': needs a continuous-time system "
                             f"(dt = {sys.dt})")
    return [float(c) for c in np.real(sys.num[0][0])], [float(c) for c in np.real(sys.den[0][0])]


@njit(cache=True)
def _deriv_der(t, x, d, u, p, dx):
    for i in range(x.size):
        dx[i] = (u[i] - x[i]) / p[0]


@njit(cache=True)
def _deriv_out(t, x, d, u, p, y):
    for i in range(x.size):
        y[i] = (u[i] - x[i]) / p[0]


@njit(cache=True)
def _deriv_jac(t, x, d, u, p, A):
    n = x.size
    for i in range(n):
        A[i, i] = A[n + i, i] = -1.0 / p[0]
        A[i, n + i] = A[n + i, n + i] = 1.0 / p[0]


class Derivative(Block):
    """Filtered derivative y = s / (a s + 1) u per element (a: time constant, s)."""
    params = {"a": Param(0.01, "s", "filter time constant", min=1e-12),
              "n": Param(1, kind="int", min=1), "x0": Param(0.0, doc="initial input value(s)")}

    def setup(self):
        self.add_input("u", self.n)
        self.add_output("y", self.n)
        self.add_states(self.n, per_element(self, self.n, "x0")[0])
        self.p = np.array([self.a])

    def kernel(self):
        return Kernel(output=_deriv_out, derivative=_deriv_der, params=self.p, jacobian=_deriv_jac)

    def c_code(self):
        return fragment("derivative", "continuous.c", "derivatives", "initial", "jacobian", dims=(self.n,),
                        state_names=tuple(self.state_names),
                        real_parameters=(real(self, "a"), real(self, "x0", self.x0)))


@njit(cache=True)
def _pid_raw(x, u, p, i):
    # p = [n, aw, kp(n), ki(n), kd(n), N(n), lo(n), hi(n), kb(n)]
    n = int(p[0])
    kp, ki, kd, nf = p[2 + i], p[2 + n + i], p[2 + 2 * n + i], p[2 + 3 * n + i]
    e = u[i]
    return kp * e + ki * x[i] + kd * nf * (e - x[n + i])


@njit(cache=True)
def _pid_out(t, x, d, u, p, y):
    n = int(p[0])
    for i in range(n):
        y[i] = min(max(_pid_raw(x, u, p, i), p[2 + 4 * n + i]), p[2 + 5 * n + i])


@njit(cache=True)
def _pid_der(t, x, d, u, p, dx):
    n = int(p[0])
    aw = p[1]
    for i in range(n):
        e = u[i]
        raw = _pid_raw(x, u, p, i)
        lo, hi = p[2 + 4 * n + i], p[2 + 5 * n + i]
        sat = min(max(raw, lo), hi)
        dx[n + i] = p[2 + 3 * n + i] * (e - x[n + i])
        if aw == 1.0:        # clamping: stop integrating while saturated and pushing outwards
            dx[i] = 0.0 if (raw > hi and e > 0.0) or (raw < lo and e < 0.0) else e
        elif aw == 2.0:      # back-calculation with gain kb
            dx[i] = e + p[2 + 6 * n + i] * (sat - raw)
        else:
            dx[i] = e


@njit(cache=True)
def _pid_jac(t, x, d, u, p, A):
    # rows [y(n), integral'(n), filter'(n)], columns [integral(n), filter(n), e(n)]
    n = int(p[0])
    aw = p[1]
    for i in range(n):
        kp, ki, kd, nf = p[2 + i], p[2 + n + i], p[2 + 2 * n + i], p[2 + 3 * n + i]
        lo, hi = p[2 + 4 * n + i], p[2 + 5 * n + i]
        e = u[i]
        raw = _pid_raw(x, u, p, i)
        inside = 1.0 if lo <= raw <= hi else 0.0
        g_int, g_filt, g_e = ki, -kd * nf, kp + kd * nf        # d raw / d (integral, filter, e)
        A[i, i], A[i, n + i], A[i, 2 * n + i] = inside * g_int, inside * g_filt, inside * g_e
        A[2 * n + i, n + i], A[2 * n + i, 2 * n + i] = -nf, nf
        if aw == 1.0:
            if not ((raw > hi and e > 0.0) or (raw < lo and e < 0.0)):
                A[n + i, 2 * n + i] = 1.0
        elif aw == 2.0:
            kb = p[2 + 6 * n + i] * (inside - 1.0)
            A[n + i, i], A[n + i, n + i] = kb * g_int, kb * g_filt
            A[n + i, 2 * n + i] = 1.0 + kb * g_e
        else:
            A[n + i, 2 * n + i] = 1.0


ANTI_WINDUP = {"none": 0.0, "clamping": 1.0, "backcalc": 2.0}


class PID(Block):
    """Parallel PID per element: y = kp e + ki/s e + kd N s/(s + N) e, limited, with anti-windup.

    States: the integrals of e (n), then the derivative filters (n).
    """
    params = {"kp": Param(1.0), "ki": Param(0.0), "kd": Param(0.0),
              "N": Param(100.0, "1/s", "derivative filter bandwidth", min=1e-9),
              "lower": Param(-np.inf), "upper": Param(np.inf),
              "anti_windup": Param("clamping", kind="choice", choices=tuple(ANTI_WINDUP)),
              "kb": Param(1.0, doc="back-calculation gain (1/s)", min=0.0),
              "n": Param(1, kind="int", min=1), "e0": Param(0.0, doc="initial error (derivative filter)"),
              "input_unit": UNIT, "output_unit": Param("", kind="str")}

    def setup(self):
        n = self.n
        vec = per_element(self, n, "kp", "ki", "kd", "N", "lower", "upper", "kb")
        if np.any(vec[4] > vec[5]):
            raise ParameterError(f"block '{self.name}' (PID): lower > upper")
        self.add_input("e", n, self.input_unit or None)
        self.add_output("y", n, self.output_unit or None)
        e0, = per_element(self, n, "e0")
        self.add_states(2 * n, np.concatenate([np.zeros(n), e0]),
                        [f"integral[{i + 1}]" for i in range(n)] + [f"filter[{i + 1}]" for i in range(n)])
        self.p = np.concatenate([[n, ANTI_WINDUP[self.anti_windup]], *vec])

    def kernel(self):
        return Kernel(output=_pid_out, derivative=_pid_der, params=self.p, jacobian=_pid_jac)

    def c_code(self):
        n = self.n
        vec = self.p[2:].reshape(7, n)
        keys = ("kp", "ki", "kd", "N", "lower", "upper", "kb")
        return fragment("pid", "continuous.c", "derivatives", "initial", "jacobian", dims=(n,),
                        state_names=tuple(self.state_names),
                        real_parameters=tuple(real(self, k, v) for k, v in zip(keys, vec))
                        + (real(self, "e0", self.x0[n:]),),
                        integer_parameters=(choice(self, "anti_windup", {k: int(v) for k, v in ANTI_WINDUP.items()}),))
