"""A small CModel for testing the FMU exporter without the robot: a damped oscillator
driven by two weighted forces,

    m a = b[1] F[1] + b[2] F[2] - d(v) - k x,   d(v) = c v (damping_law 0) or c v |v| (1),

with outputs pos (m), vel (m/s), acc (m/s2, direct feedthrough of F) and one event
indicator, the velocity.  `oscillator_rhs` is the same model in Python, `Oscillator` the
same model as a diagram block that gives its C code (for `cosim export-fmu`)."""

import numpy as np

from cosim.block import Block, Param
from cosim.fmi.cmodel import CModel, DefaultExperiment, IntegerParameter, RealParameter, Signal

OSCILLATOR_C = r"""
#include <math.h>
#include "model.h"

enum { MASS, DAMPING, STIFFNESS, B1, B2, POS0, VEL0 };

static double acceleration(const double *x, const double *u, const double *rp, const int *ip) {
    double damping = ip[0] == 0 ? rp[DAMPING] * x[1] : rp[DAMPING] * x[1] * fabs(x[1]);
    return (rp[B1] * u[0] + rp[B2] * u[1] - damping - rp[STIFFNESS] * x[0]) / rp[MASS];
}

void model_initial_state(const double *rp, const int *ip, double *x0) {
    (void)ip;
    x0[0] = rp[POS0];
    x0[1] = rp[VEL0];
}

void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    (void)t;
    dx[0] = x[1];
    dx[1] = acceleration(x, u, rp, ip);
}

void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t;
    y[0] = x[0];
    y[1] = x[1];
    y[2] = acceleration(x, u, rp, ip);
}

void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)u; (void)rp; (void)ip;
    z[0] = x[1];
}
"""

DEFAULTS = {"m": 2.0, "c": 0.8, "k": 50.0, "b": (1.0, 0.5), "pos0": 0.1, "vel0": 0.0}


def oscillator_model(name: str = "oscillator", **values) -> CModel:
    """The CModel of the test oscillator; values replace DEFAULTS (and damping_law)."""
    d = DEFAULTS | values
    return CModel(
        name=name,
        description="damped oscillator driven by two weighted forces",
        c_sources=[("oscillator.c", OSCILLATOR_C)],
        inputs=[Signal("F", 2, "N", "driving forces")],
        outputs=[Signal("pos", 1, "m", "position", depends_on=("pos",)),
                 Signal("vel", 1, "m/s", "velocity", depends_on=("vel",)),
                 Signal("acc", 1, "m/s2", "acceleration")],
        real_parameters=[RealParameter("m", d["m"], "kg", "mass"),
                         RealParameter("c", d["c"], "N.s/m", "damping coefficient"),
                         RealParameter("k", d["k"], "N/m", "stiffness"),
                         RealParameter("b", d["b"], "1", "weights of the forces"),
                         RealParameter("pos0", d["pos0"], "m", "initial position"),
                         RealParameter("vel0", d["vel0"], "m/s", "initial velocity")],
        integer_parameters=[IntegerParameter("damping_law", int(d.get("damping_law", 0)), "damping force",
                                             {0: "linear c v", 1: "quadratic c v |v|"})],
        states=["pos", "vel"],
        n_event_indicators=1,
        default_experiment=DefaultExperiment(0.0, 2.0, 1e-3, 1e-8),
    )


def oscillator_rhs(force, damping_law=0, m=2.0, c=0.8, k=50.0, b=(1.0, 0.5)):
    """dx/dt(t, x) of the oscillator for a force function force(t) -> (F1, F2) (N)."""
    def rhs(t, x):
        f1, f2 = force(t)
        damping = c * x[1] if damping_law == 0 else c * x[1] * abs(x[1])
        return np.array([x[1], (b[0] * f1 + b[1] * f2 - damping - k * x[0]) / m])
    return rhs


class Oscillator(Block):
    """The test oscillator as a block: input F (2, N), outputs pos (m), vel (m/s), acc (m/s2)."""
    params = {"m": Param(2.0, unit="kg", doc="mass"),
              "c": Param(0.8, unit="N.s/m", doc="damping coefficient"),
              "k": Param(50.0, unit="N/m", doc="stiffness"),
              "b": Param([1.0, 0.5], unit="1", doc="weights of the forces", size=2),
              "pos0": Param(0.1, unit="m", doc="initial position"),
              "vel0": Param(0.0, unit="m/s", doc="initial velocity"),
              "damping_law": Param(0, kind="int", doc="0: linear, 1: quadratic")}

    def setup(self):
        self.add_input("F", 2, unit="N")
        self.add_output("pos", 1, unit="m", feedthrough=False)
        self.add_output("vel", 1, unit="m/s", feedthrough=False)
        self.add_output("acc", 1, unit="m/s2", feedthrough=True)
        self.add_states(2, x0=[self.pos0, self.vel0], names=["pos", "vel"])

    def _rhs(self, t, x, u):
        b = tuple(np.atleast_1d(self.b))
        f = oscillator_rhs(lambda t: u[0], int(self.damping_law), float(self.m), float(self.c), float(self.k), b)
        return f(t, x)

    def output(self, t, x, d, u):
        return (x[0:1].copy(), x[1:2].copy(), self._rhs(t, x, u)[1:2])

    def derivative(self, t, x, d, u):
        return self._rhs(t, x, u)

    def c_model(self):
        return oscillator_model(self.name, m=float(self.m), c=float(self.c), k=float(self.k),
                                b=tuple(float(v) for v in np.atleast_1d(self.b)), pos0=float(self.pos0),
                                vel0=float(self.vel0), damping_law=int(self.damping_law))
