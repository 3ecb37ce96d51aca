"""The operator's set-point: joint references q_ref (rad) and tool references p_ref (m).

A continuous source whose plan the console replaces while the diagram runs, the seed's
front panel in place of the fixed TrajectoryPlanner: a C2 cubic spline through the
samples of the current move (FromTable's spline kernel), the end held. Its kernel
parameters have a fixed capacity (`capacity` samples), so a new plan is written in
place into the running (fused) plan; every plan starts at the current reference, so a
change of mode never jumps the set-point.
"""
import numpy as np

from cosim.block import Block, Kernel, Param
from cosim_blocks.robot.kinematics import LINK_LENGTHS, forward_kinematics
from cosim_blocks.sources import spline_output, spline_params, table_c_code


class OperatorReference(Block):
    """q_ref (rad) and p_ref = FK(q_ref) (m) of the operator's current move; starts holding q0."""

    params = {
        "q0": Param([0.0, 0.0, 0.0], "rad", "joint angles held at the start", size=3),
        "capacity": Param(2001, kind="int", min=2, doc="most samples of one plan"),
        "measured": Param("robot.qa", kind="str", doc="the signal of the measured joint angles (rad)"),
        "torque": Param("", kind="str", doc="the signal of the joint torques (N.m), if any"),
        "axes": Param("", kind="str", doc="the HIL block driving the axes, if any"),
    }

    def setup(self):
        self.add_output("q_ref", 3, "rad", feedthrough=False, doc="joint angle references")
        self.add_output("p_ref", 3, "m", feedthrough=False, doc="tool position references")
        self._params = np.zeros(_size(self.capacity))
        self._params[:] = self.plan_params([0.0, 1.0], np.vstack([self.q0, self.q0]))

    def plan_params(self, times, q, p=None):
        """Kernel parameters for the samples (times (m,) s, q (m, 3) rad, p (m, 3) m or FK)."""
        times = np.asarray(times, dtype=float)
        q = np.asarray(q, dtype=float).reshape(len(times), 3)
        if len(times) > self.capacity:
            raise ValueError(f"a plan of {len(times)} samples exceeds the capacity {self.capacity}")
        p = forward_kinematics(q, LINK_LENGTHS) if p is None else np.asarray(p, dtype=float)
        values = np.hstack([q, p.reshape(len(times), 3)])
        params = np.zeros(_size(self.capacity))
        spline = spline_params(times, values, clamped=True)
        params[:spline.size] = spline
        return params

    def kernel(self):
        return Kernel(output=spline_output, params=self._params)

    def c_code(self):
        """The plan it holds now, as FromTable's cubic-spline fragment (an exported FMU keeps it)."""
        p = self._kernel.params
        m = int(p[0])
        return table_c_code(self, p[:1 + m + (m - 1) * 4 * 6 + 6], True, 0)


def _size(capacity):
    """Kernel parameter count of spline_output for `capacity` samples of 6 columns."""
    return 1 + capacity + (capacity - 1) * 4 * 6 + 6
