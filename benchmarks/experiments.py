"""The seed's two experiments as plain data, shared by every implementation of the suite.

joint step (Figure 29): arm at rest at qa = 0, reference steps to 50, 20, 40 deg at
t = 0, PID P = 1, I = 0, D = 0.1, 0.1, 0 on the motor-angle error, no feed-forward,
5 s. line move (Figures 32-35): tool from A = (15, -10, 25) cm to B = (25, 15, 40) cm
at 10 cm/s along a straight line, with gravity feed-forward 5.6/5.7.
Both: reference generator 5.1-5.4 (alpha = 0.01 s), torque limit +-5 N.m, the
plant 4.44/4.45 in Appendix C's literal motor form with its viscous friction.
Angles in rad, torques in N.m, times in s.
"""
from dataclasses import dataclass, field, replace

import numpy as np

from cosim_blocks.robot import dynamics
from cosim_blocks.robot.parameters import default_vector

LINE_A = np.array([0.15, -0.10, 0.25])      # m
LINE_B = np.array([0.25, 0.15, 0.40])       # m
LINE_SPEED = 0.10                           # m/s
LINE_Q0 = np.array([-0.5880026035475676, 1.0451619938204273, -2.259608873487382])  # rad, IK(A) branch 1
LINE_START = 0.5                            # s: the move starts here
LINE_SETTLE = 0.92                          # s simulated after the move ends (t_end 4.5 s)


@dataclass(frozen=True)
class Experiment:
    """One closed-loop run: references, controller gains, plant form, tolerances."""
    name: str
    t_end: float
    qa0: np.ndarray                     # initial arm angles (rad); the plant starts in equilibrium
    reference: object                   # Reference: qa_ref(t) (rad)
    kp: np.ndarray = field(default_factory=lambda: np.array([1.0, 1.0, 1.0]))
    ki: np.ndarray = field(default_factory=lambda: np.zeros(3))
    kd: np.ndarray = field(default_factory=lambda: np.array([0.1, 0.1, 0.0]))
    derivative_filter: float = 100.0    # N (1/s) of kd N s / (s + N)
    tau_limit: float = 5.0              # N.m
    feedforward: bool = False
    alpha: float = 0.01                 # s, filter constant of 5.1 and 5.2
    motor_form: int = dynamics.MOTOR_SEED
    friction_model: int = dynamics.FRICTION_SEED
    rtol: float = 1e-3
    atol: float = 1e-6
    p: np.ndarray = field(default_factory=default_vector)

    def scaled(self, factor):
        """The same experiment run `factor` times longer."""
        return replace(self, name=f"{self.name} x{factor:g}", t_end=self.t_end * factor)

    def plant_x0(self):
        x0 = np.empty(dynamics.N_STATES)
        dynamics.equilibrium(np.asarray(self.qa0, float), self.p, x0)
        return x0

    def refgen_w0(self):
        w0 = np.empty(9)
        dynamics.refgen_equilibrium(np.asarray(self.qa0, float), self.p, w0)
        return w0


class StepReference:
    """qa_ref = initial before t_step, final from t_step on (rad)."""

    def __init__(self, initial, final, t_step=0.0):
        self.initial = np.asarray(initial, float)
        self.final = np.asarray(final, float)
        self.t_step = float(t_step)

    def __call__(self, t):
        return self.final if t >= self.t_step else self.initial

    breakpoints = ()


class SampledReference:
    """qa_ref linearly interpolated between planner samples (time (N+1,), q (N+1, 3)), held after."""

    def __init__(self, time, q):
        self.time = np.asarray(time, float)
        self.q = np.asarray(q, float)

    def __call__(self, t):
        i = int(np.searchsorted(self.time, t, side="right")) - 1
        if i >= len(self.time) - 1:
            return self.q[-1]
        if i < 0:
            return self.q[0]
        s = (t - self.time[i]) / (self.time[i + 1] - self.time[i])
        return self.q[i] + s * (self.q[i + 1] - self.q[i])

    @property
    def breakpoints(self):
        return tuple(self.time)


def joint_step():
    """Figure 29: steps 0 -> 50, 20, 40 deg at t = 0, no feed-forward, 5 s."""
    return Experiment("joint step", 5.0, np.zeros(3),
                      StepReference(np.zeros(3), np.deg2rad([50.0, 20.0, 40.0])))


def line_move():
    """Figures 32-35: A -> B at 10 cm/s with feed-forward, references from the planner block."""
    from cosim_blocks.robot.planner import TrajectoryPlanner
    q0 = LINE_Q0
    planner = TrajectoryPlanner("planner", mode="line", q0=q0, B=LINE_B, speed=LINE_SPEED,
                                t_start=LINE_START)
    return Experiment("line move", round(float(planner.time[-1]) + LINE_SETTLE, 2), q0,
                      SampledReference(planner.time, planner.q), feedforward=True)
