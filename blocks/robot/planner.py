"""The trajectory planner block (seed 5.2, Figure 16): joint and tool references against time."""

import numpy as np

from cosim_blocks.robot.kinematics import LINK_LENGTHS
from cosim_blocks.robot.trajectory import DEFAULT_JOINT_ACCEL, NI_JOINT_SPEED, joint_move, line_move
from cosim_blocks.sources import spline_output, spline_params, table_output
from cosim.block import Block, Kernel, Param
from cosim.errors import CosimError, ParameterError


class TrajectoryPlanner(Block):
    """Joint references q_ref (rad) and tool references p_ref (m) of a planned move, against time.

    mode "line": a straight line in room coordinates from FK(q0) to B at `speed`, with the
    quintic profile and the nearest inverse-kinematics branch (Appendix D); mode "joint": a
    joint-space move from q0 to q_target, every joint within `joint_speed` and `joint_accel`,
    synchronised to the slowest. Planned at setup on N + 1 samples (a point that cannot be
    reached is an error then); the outputs interpolate the samples (a cubic spline at rest at
    both ends, or linearly), hold q0 before t_start and the end of the move after it.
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
        "interpolation": Param("cubic", kind="choice", choices=("cubic", "linear"),
                               doc="between the samples: a C2 cubic spline at rest at both ends "
                                   "(smooth for the reference generator's derivatives), or linear"),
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
        # one time table of rows [q_ref, p_ref], interpolated like FromTable's
        rows = np.hstack([self.q, self.p])
        self.cubic = self.interpolation == "cubic" and len(self.time) >= 2
        self._params = (spline_params(self.time, rows, clamped=True) if self.cubic else
                        np.concatenate([[len(self.time), 0.0], self.time, rows.ravel()]))

    def next_time_event(self, t):
        """The start and the end of the move, where the references have a corner."""
        for corner in (float(self.time[0]), float(self.time[-1])):
            if corner > t + 1e-12:
                return corner
        return np.inf

    def kernel(self):
        return Kernel(output=spline_output if self.cubic else table_output, params=self._params)

    def c_code(self):
        """The precomputed time table of [q_ref, p_ref] as a FromTable C fragment."""
        from cosim_blocks.sources import table_c_code
        return table_c_code(self, self._params, self.cubic, 0, doc=" of [q_ref (rad), p_ref (m)]", corners=True)
