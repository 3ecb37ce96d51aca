"""Sampled blocks: ZeroOrderHold, UnitDelay, DiscretePID (Simulink semantics: output, then update)."""
import numpy as np

from cosim.block import Block, Discrete, Param, per_element
from cosim.errors import ParameterError
from cosim_blocks.ccode import fragment, real

PERIOD = Param(0.01, "s", "sample period", min=1e-12)
OFFSET = Param(0.0, "s", "time of the first sample", min=0.0)


class ZeroOrderHold(Block):
    """y = u sampled at t = offset + k period and held in between."""
    params = {"period": PERIOD, "offset": OFFSET, "n": Param(1, kind="int", min=1),
              "unit": Param("", kind="str")}

    def setup(self):
        self.add_input("u", self.n, self.unit or None)
        self.add_output("y", self.n, self.unit or None)
        self.sample_time = Discrete(self.period, self.offset)

    def output(self, t, x, d, u):
        return (u[0].copy(),)

    def c_code(self):
        return fragment("zero_order_hold", "discrete.c", dims=(self.n,),
                        real_parameters=(real(self, "period"), real(self, "offset")))


class UnitDelay(Block):
    """y[k] = u[k-1]: the input of the previous sample (x0 at the first)."""
    params = {"period": PERIOD, "offset": OFFSET, "x0": Param(0.0, doc="first output(s)"),
              "unit": Param("", kind="str")}

    def setup(self):
        x0 = np.atleast_1d(self.x0).astype(float)
        self.add_input("u", x0.size, self.unit or None)
        self.add_output("y", x0.size, self.unit or None, feedthrough=False)
        self.add_discrete_states(x0)
        self.sample_time = Discrete(self.period, self.offset)

    def output(self, t, x, d, u):
        return (d.copy(),)

    def update(self, t, x, d, u):
        return u[0].copy()

    def c_code(self):
        return fragment("unit_delay", "discrete.c", "update", "initial", dims=(self.d0.size,),
                        n_discrete=self.d0.size,
                        real_parameters=(real(self, "period"), real(self, "offset"), real(self, "x0", self.d0)))


class DiscretePID(Block):
    """Sampled parallel PID per element: forward-Euler integral, filtered backward difference.

    y[k] = kp e[k] + ki I[k] + kd D[k], with I[k+1] = I[k] + T e[k] (held while the output
    saturates and e pushes outwards) and D[k] = (Tf D[k-1] + e[k] - e[k-1]) / (Tf + T), Tf = 1/N.
    """
    params = {"kp": Param(1.0), "ki": Param(0.0), "kd": Param(0.0),
              "N": Param(100.0, "1/s", "derivative filter bandwidth", min=1e-9),
              "period": PERIOD, "offset": OFFSET,
              "lower": Param(-np.inf), "upper": Param(np.inf), "n": Param(1, kind="int", min=1)}

    def setup(self):
        n = self.n
        self.g = per_element(self, n, "kp", "ki", "kd", "N", "lower", "upper")
        if np.any(self.g[4] > self.g[5]):
            raise ParameterError(f"block '{self.name}' (DiscretePID): lower > upper")
        self.add_input("e", n)
        self.add_output("y", n)
        # d = [integral (n), previous error (n), filtered derivative (n), started flag]
        self.add_discrete_states(np.zeros(3 * n + 1))
        self.sample_time = Discrete(self.period, self.offset)

    def c_code(self):
        kp, ki, kd, nf, lo, hi = self.g
        return fragment("discrete_pid", "discrete.c", "update", dims=(self.n,), n_discrete=self.d0.size,
                        real_parameters=(real(self, "kp", kp), real(self, "ki", ki), real(self, "kd", kd),
                                         real(self, "N", nf), real(self, "period"), real(self, "offset"),
                                         real(self, "lower", lo), real(self, "upper", hi)))

    def _terms(self, d, e):
        n = self.n
        kp, ki, kd, nf, lo, hi = self.g
        started = d[3 * n] > 0
        tf = 1.0 / nf
        deriv = (tf * d[2 * n:3 * n] + (e - d[n:2 * n])) / (tf + self.period) if started \
            else np.zeros(n)
        raw = kp * e + ki * d[:n] + kd * deriv
        return raw, np.clip(raw, lo, hi), deriv

    def output(self, t, x, d, u):
        return (self._terms(d, u[0])[1],)

    def update(self, t, x, d, u):
        n, e = self.n, u[0]
        raw, sat, deriv = self._terms(d, e)
        windup = ((raw > self.g[5]) & (e > 0)) | ((raw < self.g[4]) & (e < 0))
        new = d.copy()
        new[:n] = d[:n] + np.where(windup, 0.0, self.period * e)
        new[n:2 * n] = e
        new[2 * n:3 * n] = deriv
        new[3 * n] = 1.0
        return new
