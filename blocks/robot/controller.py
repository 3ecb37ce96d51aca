"""JointController: diagonal PID on the motor-angle error with gravity feed-forward (seed 5.4-5.7).

e = qm_ref - qm (5.5, rad, motor side); per joint
  tau = sat( P e + I/s e + D N s/(s + N) e + tau_ff ),  |tau| <= torque_limit (5 N.m)
with tau_ff = n G(qa_ref) (5.6, 5.7: the halves are the gear ratio; G_1 = 0)
when feed_forward is on, computed with the controller's OWN copy of the model
parameters (overrides/scales inject a model error). Anti-windup: "clamping"
stops the integral while the output is saturated and the error pushes further
out; "backcalc" feeds kb (sat - raw) back into it. States: the integral terms
(N.m, I e integrated) and the derivative filters (rad).
Two options beyond the seed: feed_forward_terms = "model" adds the inertia and
Coriolis torques of the reference trajectory (feedforward.py; inputs qad_ref,
qadd_ref), and a gain_table over the joint angles 2 and 3 schedules P, I, D on
qa_ref (schedule.py).
"""
import numpy as np
from numba import carray, njit

from cosim.block import Block, Kernel, Param
from cosim.errors import ParameterError
from cosim.pointers import stack_floats

from . import dynamics as dy
from . import feedforward as ff_model
from . import schedule as sch
from .parameters import NP, PARAM_INDEX
from .plant import robot_parameters

ANTI_WINDUP = {"none": 0.0, "clamping": 1.0, "backcalc": 2.0}
# kernel parameters after the robot's: P(3), I(3), D(3), N, feed_forward, limit, anti_windup, kb,
# derivative weight c, then the gain schedule (schedule.py; [0] without one). feed_forward: 0 off,
# 1 gravity, 2 the model's (then u = [qa_ref, qm_ref, qm, qad_ref(3), qadd_ref(3)])
FEED_FORWARD_TERMS = {"gravity": 1.0, "model": 2.0}
_P, _I, _D = NP, NP + 3, NP + 6
_NF, _FF, _LIM, _AW, _KB, _CW, _S = NP + 9, NP + 10, NP + 11, NP + 12, NP + 13, NP + 14, NP + 15
_PARTIALS = 2 * sch.GAINS        # d gains / d qa_ref[2, 3]


@njit(cache=True)
def _gains(u, p, g, dg):
    """The nine gains [P(3), I(3), D(3)] into g, scheduled on qa_ref(2, 3) when the block has a
    table; their partials d g / d qa_ref[2, 3] into dg (9 x 2)."""
    if p[_S] == 0.0:
        for k in range(sch.GAINS):
            g[k] = p[_P + k]
            dg[k, 0] = 0.0
            dg[k, 1] = 0.0
    else:
        sch.scheduled_gains(p[_S:], u[1], u[2], g, dg)


@njit(cache=True)
def _raw_torque(x, u, p, g, raw):
    """Unlimited torque per joint into raw (3) with gains g (9); u = [qa_ref(3), qm_ref(3), qm(3)
    (, qad_ref(3), qadd_ref(3))]."""
    if p[_FF] == 1.0:
        dy.gravity_feedforward(u[0:3], p[:NP], raw)     # the feed-forward, then the PID on it
    elif p[_FF] == 2.0:
        ff_model.model_feedforward(u[0:3], u[9:12], u[12:15], p[:NP], raw)
    else:
        for j in range(3):
            raw[j] = 0.0
    for j in range(3):
        e = u[3 + j] - u[6 + j]
        raw[j] += g[j] * e + x[j] + g[6 + j] * p[_NF] * (e - x[3 + j])
        if p[_CW] != 1.0:       # the reference's share of the derivative, weighted by c
            raw[j] -= (1.0 - p[_CW]) * g[6 + j] * p[_NF] * (u[3 + j] - x[6 + j])


@njit(cache=True)
def _controller_output(t, x, d, u, p, y):
    g = carray(stack_floats(sch.GAINS), sch.GAINS)        # scratch on the stack: no malloc
    _gains(u, p, g, carray(stack_floats(_PARTIALS), (sch.GAINS, 2)))
    _raw_torque(x, u, p, g, y)
    lim = p[_LIM]
    for j in range(3):
        y[j] = min(max(y[j], -lim), lim)


@njit(cache=True)
def _controller_derivative(t, x, d, u, p, dx):
    """The integrals' and filters' derivatives; the unlimited torque only where anti-windup
    needs it (clamping stops only a non-zero push)."""
    g = carray(stack_floats(sch.GAINS), sch.GAINS)        # scratch on the stack: no malloc
    _gains(u, p, g, carray(stack_floats(_PARTIALS), (sch.GAINS, 2)))
    pushing = False
    for j in range(3):
        e = u[3 + j] - u[6 + j]
        dx[j] = g[3 + j] * e
        dx[3 + j] = p[_NF] * (e - x[3 + j])
        if p[_CW] != 1.0:
            dx[6 + j] = p[_NF] * (u[3 + j] - x[6 + j])
        pushing = pushing or dx[j] != 0.0
    if p[_AW] == 0.0 or (p[_AW] == 1.0 and not pushing):
        return
    raw = carray(stack_floats(3), 3)
    _raw_torque(x, u, p, g, raw)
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
    # rows [tau(3), integral'(3), filter'(3), reference filter'(3) if c < 1],
    # columns [integral(3), filter(3), reference filter(3) if c < 1, u(9, or 15 with the model's feed-forward)]
    g = np.empty(sch.GAINS)
    dg = np.empty((sch.GAINS, 2))
    _gains(u, p, g, dg)
    raw = np.empty(3)
    _raw_torque(x, u, p, g, raw)
    ff = np.zeros((3, 9))             # d tau_ff / d [qa_ref, qad_ref, qadd_ref]
    if p[_FF] == 1.0:
        grav = np.zeros((3, 3))
        dy.gravity_feedforward_jacobian(u[0:3], p[:NP], grav)
        for j in range(3):
            for k in range(3):
                ff[j, k] = grav[j, k]
    elif p[_FF] == 2.0:
        ff_model.model_feedforward_jacobian(u[0:3], u[9:12], u[12:15], p[:NP], ff)
    lim, nf = p[_LIM], p[_NF]
    o = x.size                        # u's first column
    w = (1.0 - p[_CW]) * nf           # the reference filter's weight in the derivative
    draw = np.zeros((3, A.shape[1]))  # d raw / d [x, u]
    for j in range(3):
        e = u[3 + j] - u[6 + j]
        draw[j, j] = 1.0
        draw[j, 3 + j] = -g[6 + j] * nf
        draw[j, o + 3 + j] = g[j] + g[6 + j] * (nf - w)
        draw[j, o + 6 + j] = -(g[j] + g[6 + j] * nf)
        if o > 6:
            draw[j, 6 + j] = g[6 + j] * w
        for k in range(3):
            draw[j, o + k] = ff[j, k]
            if A.shape[1] > o + 9:
                draw[j, o + 9 + k] = ff[j, 3 + k]
                draw[j, o + 12 + k] = ff[j, 6 + k]
        derivative = nf * (e - x[3 + j])
        if o > 6:
            derivative -= w * (u[3 + j] - x[6 + j])
        for m in range(2):            # the schedule's slopes along qa_ref[2], qa_ref[3]
            draw[j, o + 1 + m] += dg[j, m] * e + dg[6 + j, m] * derivative
    for j in range(3):
        inside = 1.0 if -lim <= raw[j] <= lim else 0.0
        for c in range(A.shape[1]):     # a loop, not a row slice: no shape-error path to compile
            A[j, c] = inside * draw[j, c]
        A[6 + j, 3 + j] = -nf
        A[6 + j, o + 3 + j] = nf
        A[6 + j, o + 6 + j] = -nf
        if o > 6:
            A[9 + j, 6 + j] = -nf
            A[9 + j, o + 3 + j] = nf
        e = u[3 + j] - u[6 + j]
        push = g[3 + j] * e
        outward = (raw[j] > lim and push > 0.0) or (raw[j] < -lim and push < 0.0)
        if not (p[_AW] == 1.0 and outward):
            A[3 + j, o + 3 + j] = g[3 + j]
            A[3 + j, o + 6 + j] = -g[3 + j]
            for m in range(2):
                A[3 + j, o + 1 + m] += dg[3 + j, m] * e
        if p[_AW] == 2.0:
            for c in range(A.shape[1]):
                A[3 + j, c] += p[_KB] * (inside - 1.0) * draw[j, c]


class JointController(Block):
    """Diagonal PID on qm_ref - qm (rad) plus gravity (or the model's) feed-forward from qa_ref -> motor torques tau (N.m)."""

    params = {
        "P": Param([1.0, 1.0, 1.0], "N.m/rad", "proportional gains (one or three)"),
        "I": Param([0.0, 0.0, 0.0], "N.m/(rad.s)", "integral gains (one or three)"),
        "D": Param([0.1, 0.1, 0.0], "N.m.s/rad", "derivative gains (one or three)"),
        "N": Param(100.0, "1/s", "derivative filter bandwidth", min=1e-9),
        "feed_forward": Param(False, kind="bool", doc="add the gravity feed-forward 5.6, 5.7"),
        "feed_forward_terms": Param("gravity", kind="choice", choices=tuple(FEED_FORWARD_TERMS),
                                    doc="with feed_forward: 'gravity' n G(qa_ref) (the seed's), 'model' n (M qadd_ref "
                                    "+ C + G) from the inputs qad_ref and qadd_ref (feedforward.py)"),
        "schedule_q2": Param([], "rad", "joint 2 angles of the gain table's grid (ascending; empty: fixed P, I, D)"),
        "schedule_q3": Param([], "rad", "joint 3 angles of the gain table's grid (ascending)"),
        "gain_table": Param([], kind="any", doc="gains at the grid points, len(schedule_q2) x len(schedule_q3) x "
                            "[P(3), I(3), D(3)], interpolated bilinearly at qa_ref (schedule.py); replaces P, I, D"),
        "torque_limit": Param(5.0, "N.m", "output limit +-", min=0.0),
        "anti_windup": Param("clamping", kind="choice", choices=tuple(ANTI_WINDUP)),
        "kb": Param(10.0, "1/s", "back-calculation gain", min=0.0),
        "derivative_weight": Param(1.0, "1", "c: the derivative acts on c qm_ref - qm (1: on the error, as in "
                                   "the seed; 0: on the measurement only, no kick from a reference step)",
                                   min=0.0, max=1.0),
        "qa_ref0": Param([0.0, 0.0, 0.0], "rad", "initial arm-angle reference (as the reference generator's): "
                         "with derivative_weight < 1 the reference filter starts at rest there", size=3),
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
        model = self.feed_forward and self.feed_forward_terms == "model"
        if model:
            self.add_input("qad_ref", 3, "rad/s", doc="arm speed reference (the model's feed-forward)")
            self.add_input("qadd_ref", 3, "rad/s2", doc="arm acceleration reference (the model's feed-forward)")
        self.add_output("tau", 3, "N.m", feedthrough=True, doc="motor torques")
        names = [f"integral[{j}]" for j in (1, 2, 3)] + [f"filter[{j}]" for j in (1, 2, 3)]
        x0 = np.zeros(6)
        if self.derivative_weight != 1.0:     # the reference's filter, at rest at qm_ref(0)
            w0 = np.empty(9)
            dy.refgen_equilibrium(np.asarray(self.qa_ref0, float), self.p_robot, w0)
            x0 = np.concatenate([x0, w0[6:] / self.p_robot[PARAM_INDEX["n1"]:PARAM_INDEX["n1"] + 3]])
            names += [f"reference_filter[{j}]" for j in (1, 2, 3)]
        self.add_states(x0.size, x0, names)
        scheduled = len(np.atleast_1d(self.schedule_q2)) > 0
        schedule = (sch.pack(self.schedule_q2, self.schedule_q3, self.gain_table, where) if scheduled else [0.0])
        ff = FEED_FORWARD_TERMS[self.feed_forward_terms] if self.feed_forward else 0.0
        self.p = np.concatenate([self.p_robot, *gains,
                                 [self.N, ff, self.torque_limit, ANTI_WINDUP[self.anti_windup], self.kb,
                                  self.derivative_weight], schedule])

    def kernel(self):
        return Kernel(output=_controller_output, derivative=_controller_derivative, params=self.p,
                      jacobian=_controller_jacobian)

    def c_code(self):
        """C fragment (blocks/robot/c/robot_blocks.c): gains, limits and the feed-forward's model parameters."""
        from .ccode import robot_fragment
        from cosim_blocks.ccode import choice, real
        from cosim.fmi.errors import ExportError
        if self.p[_S] != 0.0:
            raise ExportError(f"block '{self.name}' (JointController), parameter 'gain_table': a gain schedule "
                              "has no C fragment; export the controller with fixed P, I, D")
        gains = tuple(real(self, k, self.p[i:i + 3]) for k, i in (("P", _P), ("I", _I), ("D", _D)))
        return robot_fragment(self, "joint_controller", "derivatives", "initial", "jacobian",
                              real_parameters=gains + tuple(real(self, k) for k in
                                                            ("N", "torque_limit", "kb", "derivative_weight", "qa_ref0")),
                              integer_parameters=(choice(self, "feed_forward", {False: 0, True: 1}),
                                                  choice(self, "anti_windup", {k: int(v) for k, v in ANTI_WINDUP.items()}),
                                                  choice(self, "feed_forward_terms", {"gravity": 0, "model": 1})),
                              state_names=tuple(self.state_names))
