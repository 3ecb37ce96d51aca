"""ReferenceGenerator: arm-angle references to motor-angle references (seed 5.1-5.4).

qad_ref = s/(alpha s + 1) qa_ref (5.1), qadd_ref = s/(alpha s + 1) qad_ref (5.2),
and qm_ref from the arm equation 4.42 solved for the motor angle (5.3, 5.4):
  (K + s D) n qm_ref = M(qa_ref) qadd_ref + C(qa_ref, qad_ref) + G(qa_ref) + K qa_ref + D qad_ref
(the seed's factor 2 is 1/n). Nine states (two filters and the (K + s D)^-1
filter per joint); it starts at rest at qa_ref0, where qm_ref is the plant's
static-equilibrium motor angle. Its model parameters can be overridden or
scaled apart from the plant's.
"""
import numpy as np
from numba import njit

from cosim.block import Block, Kernel, Param

from . import dynamics as dy
from .parameters import NP
from .plant import robot_parameters


@njit(cache=True)
def _refgen_output(t, x, d, u, p, y):
    dy.refgen_outputs(x, u, p[NP], p[:NP], y)


@njit(cache=True)
def _refgen_derivative(t, x, d, u, p, dx):
    dy.refgen_derivatives(x, u, p[NP], p[:NP], dx)


@njit(cache=True)
def _refgen_jacobian(t, x, d, u, p, A):
    dy.refgen_jacobian(x, u, p[NP], p[:NP], A)


class ReferenceGenerator(Block):
    """qa_ref (rad) -> qm_ref (rad, motor side), with estimates of qad_ref (rad/s) and qadd_ref (rad/s2)."""

    params = {
        "alpha": Param(0.01, "s", "time constant of the derivative filters 5.1, 5.2", min=1e-9),
        "qa_ref0": Param([0.0, 0.0, 0.0], "rad", "initial arm-angle reference (starts at rest there)", size=3),
        "overrides": Param({}, kind="any", doc="model parameter values by name"),
        "scales": Param({}, kind="any", doc="model parameter factors by name"),
    }

    def setup(self):
        where = f"block '{self.name}' ({self.type_name()})"
        self.p_robot = robot_parameters(self.overrides, self.scales, where)
        self.add_input("qa_ref", 3, "rad", doc="arm-angle reference")
        self.add_output("qm_ref", 3, "rad", feedthrough=False, doc="motor-angle reference (motor side)")
        self.add_output("qad_ref", 3, "rad/s", feedthrough=True, doc="estimated arm speed reference")
        self.add_output("qadd_ref", 3, "rad/s2", feedthrough=True, doc="estimated arm acceleration reference")
        w0 = np.empty(9)
        dy.refgen_equilibrium(np.asarray(self.qa_ref0, dtype=float), self.p_robot, w0)
        names = ([f"qa_filter[{j}]" for j in (1, 2, 3)] + [f"qad_filter[{j}]" for j in (1, 2, 3)]
                 + [f"n_qm_ref[{j}]" for j in (1, 2, 3)])
        self.add_states(9, w0, names)
        self.p = np.concatenate([self.p_robot, [self.alpha]])

    def kernel(self):
        return Kernel(output=_refgen_output, derivative=_refgen_derivative, params=self.p,
                      jacobian=_refgen_jacobian)

    def c_code(self):
        """C fragment (blocks/robot/c/robot_blocks.c): alpha, qa_ref0 and the model parameters."""
        from .ccode import robot_fragment
        from cosim_blocks.ccode import real
        return robot_fragment(self, "reference_generator", "derivatives", "initial", "jacobian",
                              real_parameters=(real(self, "alpha"), real(self, "qa_ref0")),
                              state_names=tuple(self.state_names))
