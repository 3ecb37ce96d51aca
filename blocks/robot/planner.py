"""The trajectory planner block (seed 5.2, Figure 16): joint and tool references against time."""

import numpy as np
from numba import njit

from blocks.robot.kinematics import LINK_LENGTHS
from blocks.robot.trajectory import DEFAULT_JOINT_ACCEL, NI_JOINT_SPEED, joint_move, line_move
from cosim.block import Block, Kernel, Param
from cosim.errors import CosimError, ParameterError


@njit(cache=True)
def _planner_out(t, x, d, u, p, y):
    # p = [m, t_1..t_m, q_11 q_12 q_13 .. q_m3, p_11 p_12 p_13 .. p_m3]; y = [q_ref, p_ref]
    m = int(p[0])
    times = p[1 : 1 + m]
    if t <= times[0]:
        k, w = 0, 0.0
    elif t >= times[m - 1]:
        k, w = m - 1, 0.0
    else:
        k = np.searchsorted(times, t, side="right") - 1
        w = (t - times[k]) / (times[k + 1] - times[k])
    q_base = 1 + m
    p_base = 1 + 4 * m
    for i in range(3):
        q0 = p[q_base + 3 * k + i]
        p0 = p[p_base + 3 * k + i]
        if w == 0.0:
            y[i] = q0
            y[3 + i] = p0
        else:
            y[i] = q0 + w * (p[q_base + 3 * (k + 1) + i] - q0)
            y[3 + i] = p0 + w * (p[p_base + 3 * (k + 1) + i] - p0)


class TrajectoryPlanner(Block):
    """Joint references q_ref (rad) and tool references p_ref (m) of a planned move, against time.

    mode "line": a straight line in room coordinates from FK(q0) to B at `speed`, with the
    quintic profile and the nearest inverse-kinematics branch (Appendix D); mode "joint": a
    joint-space move from q0 to q_target, every joint within `joint_speed` and `joint_accel`,
    synchronised to the slowest. Planned at setup on N + 1 samples (a point that cannot be
    reached is an error then); the outputs interpolate the samples linearly, hold q0 before
    t_start and the end of the move after it.
    """

    params = {
        "mode": Param("line", kind="choice", choices=("line", "joint"), doc="line move or joint move"),
        "q0": Param([0.0, 0.0, 0.0], "rad", "start joint angles (the line starts at FK(q0))", size=3),
        "B": Param([0.25, 0.15, 0.40], "m", "line move: target tool position", size=3),
        "speed": Param(0.10, "m/s", "line move: speed, t_f = |AB| / speed", min=0.0),
        "q_target": Param([0.0, 0.0, 0.0], "rad", "joint move: target joint angles", size=3),
        "joint_speed": Param(float(NI_JOINT_SPEED), "rad/s", "joint move: speed limit, one or per joint", min=0.0),
        "joint_accel": Param(
            float(DEFAULT_JOINT_ACCEL), "rad/s2", "joint move: acceleration limit, one or per joint", min=0.0
        ),
        "profile": Param("quintic", kind="choice", choices=("quintic", "trapezoid"), doc="joint move: profile"),
        "t_start": Param(0.0, "s", "the move starts here; q0 is held before"),
        "N": Param(500, kind="int", min=1, doc="number of sample intervals of the plan"),
        "lengths": Param(LINK_LENGTHS.tolist(), "m", "link lengths L1, L2, L3 (Appendix C)", size=3, min=0.0),
    }

    def setup(self):
        self.add_output("q_ref", 3, "rad", feedthrough=False, doc="joint angle references")
        self.add_output("p_ref", 3, "m", feedthrough=False, doc="tool position references")
        try:
            if self.mode == "line":
                plan = line_move(self.q0, self.B, self.speed, n=self.N, lengths=self.lengths)
            else:
                plan = joint_move(self.q0, self.q_target, self.joint_speed, self.joint_accel,
                                  self.profile, n=self.N, lengths=self.lengths)
        except CosimError as err:
            raise ParameterError(f"block '{self.name}' ({self.type_name()}): {err}") from None
        self.time = plan.time + self.t_start
        self.q = plan.q
        self.p = plan.p
        self._params = np.concatenate([[len(self.time)], self.time, self.q.ravel(), self.p.ravel()])

    def next_time_event(self, t):
        """The start and the end of the move, where the references have a corner."""
        later = self.time[[0, -1]][self.time[[0, -1]] > t + 1e-12]
        return later[0] if later.size else np.inf

    def kernel(self):
        return Kernel(output=_planner_out, params=self._params)
