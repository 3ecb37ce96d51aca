"""A test block that gives C code of itself, for SSP archives without the robot's controller:
a joint PD on the motor angles, tau = P (q_ref - qm) - D qmd (N.m), no states, every output
fed through.  `JointPD` is the Python block; its `c_model()` the same law in C."""
import numpy as np

from cosim.block import Block, Param
from cosim.fmi.cmodel import CModel, DefaultExperiment, RealParameter, Signal

PD_C = r"""
#include "model.h"

void model_initial_state(const double *rp, const int *ip, double *x0) { (void)rp; (void)ip; (void)x0; }

void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)dx;
}

void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)x; (void)ip;
    for (int j = 0; j < 3; j++)
        y[j] = rp[j] * (rp[6 + j] - u[j]) - rp[3 + j] * u[3 + j];
}

void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
"""


class JointPD(Block):
    """tau = P (q_ref - qm) - D qmd per joint (N.m)."""
    params = {"P": Param([1.0, 1.0, 1.0], unit="N.m/rad", size=3, doc="proportional gains"),
              "D": Param([0.02, 0.02, 0.02], unit="N.m.s/rad", size=3, doc="derivative gains"),
              "q_ref": Param([0.5, 0.3, -0.4], unit="rad", size=3, doc="set-points")}

    def setup(self):
        self.add_input("qm", 3, unit="rad")
        self.add_input("qmd", 3, unit="rad/s")
        self.add_output("tau", 3, unit="N.m", feedthrough=True)

    def output(self, t, x, d, u):
        return (np.asarray(self.P) * (np.asarray(self.q_ref) - u[0]) - np.asarray(self.D) * u[1],)

    def c_model(self):
        return CModel(
            name=self.name, description="joint PD on the motor angles", c_sources=[("pd.c", PD_C)],
            inputs=[Signal("qm", 3, "rad", "motor angles"), Signal("qmd", 3, "rad/s", "motor speeds")],
            outputs=[Signal("tau", 3, "N.m", "motor torques")],
            real_parameters=[RealParameter("P", tuple(np.asarray(self.P, float)), "N.m/rad", "proportional gains"),
                             RealParameter("D", tuple(np.asarray(self.D, float)), "N.m.s/rad", "derivative gains"),
                             RealParameter("q_ref", tuple(np.asarray(self.q_ref, float)), "rad", "set-points")],
            default_experiment=DefaultExperiment(0.0, 1.0, 1e-3, 1e-8))
