"""JointController: diagonal PID on the motor-angle error with gravity feed-forward (seed 5.4-5.7).

e = qm_ref - qm (5.5, rad, motor side); per joint
  tau = sat( P e + I/s e + D N s/(s + N) e + tau_ff ),  |tau| <= torque_limit (5 N.m)
with tau_ff = n G(qa_ref) (5.6, 5.7: the halves are the gear ratio; G_1 = 0)
when feed_forward is on, computed with the controller's OWN copy of the model
parameters (overrides/scales inject a model error). Anti-windup: "clamping"
stops the integral while the output is saturated and the error pushes further
out; "backcalc" feeds kb (sat - raw) back into it. States: the integral terms
(N.m, I e integrated) and the derivative filters (rad).
"""
import numpy as np
from numba import njit

from cosim.block import Block, Kernel, Param
from cosim.errors import ParameterError

from . import dynamics as dy
from .parameters import NP
from .plant import robot_parameters

ANTI_WINDUP = {"none": 0.0, "clamping": 1.0, "backcalc": 2.0}
# kernel parameters after the robot's: P(3), I(3), D(3), N, feed_forward, limit, anti_windup, kb
_P, _I, _D = NP, NP + 3, NP + 6
_NF, _FF, _LIM, _AW, _KB = NP + 9, NP + 10, NP + 11, NP + 12, NP + 13


@njit(cache=True)
def _raw_torque(x, u, p, raw):
    """Unlimited torque per joint into raw (3); u = [qa_ref(3), qm_ref(3), qm(3)]."""
    if p[_FF] != 0.0:
        dy.gravity_feedforward(u[0:3], p[:NP], raw)     # the feed-forward, then the PID on it
    else:
        for j in range(3):
            raw[j] = 0.0
    for j in range(3):
        e = u[3 + j] - u[6 + j]
        raw[j] += p[_P + j] * e + x[j] + p[_D + j] * p[_NF] * (e - x[3 + j])


@njit(cache=True)
def _controller_output(t, x, d, u, p, y):
    _raw_torque(x, u, p, y)
    lim = p[_LIM]
    for j in range(3):
        y[j] = min(max(y[j], -lim), lim)


@njit(cache=True)
def _controller_derivative(t, x, d, u, p, dx):
    """The integrals' and filters' derivatives; the unlimited torque only where anti-windup
    needs it (clamping stops only a non-zero push)."""
    pushing = False
    for j in range(3):
        e = u[3 + j] - u[6 + j]
        dx[j] = p[_I + j] * e
        dx[3 + j] = p[_NF] * (e - x[3 + j])
        pushing = pushing or dx[j] != 0.0
    if p[_AW] == 0.0 or (p[_AW] == 1.0 and not pushing):
        return
    raw = np.empty(3)
    _raw_torque(x, u, p, raw)
    lim = p[_LIM]
    for j in range(3):
        push = dx[j]
        if p[_AW] == 1.0:
            outward = (raw[j] > lim and push > 0.0) or (raw[j] < -lim and push < 0.0)
            dx[j] = 0.0 if outward else push
        else:
            dx[j] = push + p[_KB] * (min(max(raw[j], -lim), lim) - raw[j])


@njit(cache=True)
def _controller_jacobian(t, x, d, u, p, A):
    # rows [tau(3), integral'(3), filter'(3)], columns [integral(3), filter(3), u(9)]
    raw = np.empty(3)
    _raw_torque(x, u, p, raw)
    ff = np.zeros((3, 3))
    if p[_FF] != 0.0:
        dy.gravity_feedforward_jacobian(u[0:3], p[:NP], ff)
    lim, nf = p[_LIM], p[_NF]
    draw = np.zeros((3, 15))          # d raw / d [x, u]
    for j in range(3):
        draw[j, j] = 1.0
        draw[j, 3 + j] = -p[_D + j] * nf
        draw[j, 9 + j] = p[_P + j] + p[_D + j] * nf
        draw[j, 12 + j] = -(p[_P + j] + p[_D + j] * nf)
        for k in range(3):
            draw[j, 6 + k] = ff[j, k]
    for j in range(3):
        inside = 1.0 if -lim <= raw[j] <= lim else 0.0
        for c in range(A.shape[1]):     # a loop, not a row slice: no shape-error path to compile
            A[j, c] = inside * draw[j, c]
        A[6 + j, 3 + j] = -nf
        A[6 + j, 9 + j] = nf
        A[6 + j, 12 + j] = -nf
        e = u[3 + j] - u[6 + j]
        push = p[_I + j] * e
        outward = (raw[j] > lim and push > 0.0) or (raw[j] < -lim and push < 0.0)
        if not (p[_AW] == 1.0 and outward):
            A[3 + j, 9 + j] = p[_I + j]
            A[3 + j, 12 + j] = -p[_I + j]
        if p[_AW] == 2.0:
            for c in range(A.shape[1]):
                A[3 + j, c] += p[_KB] * (inside - 1.0) * draw[j, c]


class JointController(Block):
    """Diagonal PID on qm_ref - qm (rad) plus gravity feed-forward from qa_ref -> motor torques tau (N.m)."""

    params = {
        "P": Param([1.0, 1.0, 1.0], "N.m/rad", "proportional gains (one or three)"),
        "I": Param([0.0, 0.0, 0.0], "N.m/(rad.s)", "integral gains (one or three)"),
        "D": Param([0.1, 0.1, 0.0], "N.m.s/rad", "derivative gains (one or three)"),
        "N": Param(100.0, "1/s", "derivative filter bandwidth", min=1e-9),
        "feed_forward": Param(False, kind="bool", doc="add the gravity feed-forward 5.6, 5.7"),
        "torque_limit": Param(5.0, "N.m", "output limit +-", min=0.0),
        "anti_windup": Param("clamping", kind="choice", choices=tuple(ANTI_WINDUP)),
        "kb": Param(10.0, "1/s", "back-calculation gain", min=0.0),
        "overrides": Param({}, kind="any", doc="feed-forward model parameter values by name"),
        "scales": Param({}, kind="any", doc="feed-forward model parameter factors by name, e.g. {m2 = 1.25}"),
    }

    def setup(self):
        where = f"block '{self.name}' ({self.type_name()})"
        self.p_robot = robot_parameters(self.overrides, self.scales, where)
        gains = []
        for key in ("P", "I", "D"):
            value = np.atleast_1d(getattr(self, key))
            if value.size not in (1, 3):
                raise ParameterError(f"{where}, parameter '{key}': needs 1 or 3 values, got {value.size}")
            gains.append(np.broadcast_to(value, (3,)).astype(float))
        self.add_input("qa_ref", 3, "rad", doc="arm-angle reference (feed-forward)")
        self.add_input("qm_ref", 3, "rad", doc="motor-angle reference")
        self.add_input("qm", 3, "rad", doc="measured motor angles")
        self.add_output("tau", 3, "N.m", feedthrough=True, doc="motor torques")
        self.add_states(6, np.zeros(6), [f"integral[{j}]" for j in (1, 2, 3)]
                        + [f"filter[{j}]" for j in (1, 2, 3)])
        self.p = np.concatenate([self.p_robot, *gains,
                                 [self.N, float(self.feed_forward), self.torque_limit,
                                  ANTI_WINDUP[self.anti_windup], self.kb]])

    def kernel(self):
        return Kernel(output=_controller_output, derivative=_controller_derivative, params=self.p,
                      jacobian=_controller_jacobian)

    def c_code(self):
        """C fragment (blocks/robot/c/robot_blocks.c): gains, limits and the feed-forward's model parameters."""
        from .ccode import robot_fragment
        from cosim_blocks.ccode import choice, real
        gains = tuple(real(self, k, self.p[i:i + 3]) for k, i in (("P", _P), ("I", _I), ("D", _D)))
        return robot_fragment(self, "joint_controller", "derivatives",
                              real_parameters=gains + tuple(real(self, k) for k in ("N", "torque_limit", "kb")),
                              integer_parameters=(choice(self, "feed_forward", {False: 0, True: 1}),
                                                  choice(self, "anti_windup", {k: int(v) for k, v in ANTI_WINDUP.items()})),
                              state_names=tuple(self.state_names))
