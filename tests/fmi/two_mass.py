"""The two-mass oscillator, the classic co-simulation benchmark, as two Co-Simulation FMUs
coupled force/displacement (built with the project's exporter and gcc):

    mass1:  m1 a1 = -k1 x1 - d1 v1 + F        inputs F;      outputs x1, v1
    mass2:  m2 a2 = -k2 x2 - d2 v2 - F        inputs x1, v1; output F (direct feedthrough)
            F = kc (x2 - x1) + dc (v2 - v1)   the coupling spring and damper

Both are linear: `reference(t)` is the exact solution (matrix exponential)."""
import numpy as np
from scipy.linalg import expm

from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim.fmi.cmodel import CModel, DefaultExperiment, RealParameter, Signal

P = {"m1": 1.0, "k1": 10.0, "d1": 0.0, "m2": 1.0, "k2": 10.0, "d2": 0.0, "kc": 1000.0, "dc": 1.0,
     "x10": 0.1, "x20": 0.0}

MASS1_C = r"""
#include "model.h"
enum { M, K, D, X0 };
void model_initial_state(const double *rp, const int *ip, double *x0) {
    (void)ip; x0[0] = rp[X0]; x0[1] = 0.0;
}
void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip,
                       double *dx) {
    (void)t; (void)ip;
    dx[0] = x[1];
    dx[1] = (u[0] - rp[K] * x[0] - rp[D] * x[1]) / rp[M];
}
void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)u; (void)rp; (void)ip;
    y[0] = x[0]; y[1] = x[1];
}
void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
"""

MASS2_C = r"""
#include "model.h"
enum { M, K, D, KC, DC, X0 };
static double force(const double *x, const double *u, const double *rp) {
    return rp[KC] * (x[0] - u[0]) + rp[DC] * (x[1] - u[1]);
}
void model_initial_state(const double *rp, const int *ip, double *x0) {
    (void)ip; x0[0] = rp[X0]; x0[1] = 0.0;
}
void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip,
                       double *dx) {
    (void)t; (void)ip;
    dx[0] = x[1];
    dx[1] = (-rp[K] * x[0] - rp[D] * x[1] - force(x, u, rp)) / rp[M];
}
void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)ip;
    y[0] = force(x, u, rp);
}
void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
"""

_EXPERIMENT = DefaultExperiment(0.0, 5.0, 1e-3, 1e-8)


def mass1_model(p=P):
    return CModel(
        name="mass1", description="mass 1 on a spring, driven by the coupling force",
        c_sources=[("mass1.c", MASS1_C)],
        inputs=[Signal("F", 1, "N", "coupling force")],
        outputs=[Signal("x1", 1, "m", "position", depends_on=("x1",)),
                 Signal("v1", 1, "m/s", "velocity", depends_on=("v1",))],
        real_parameters=[RealParameter("m1", p["m1"], "kg"), RealParameter("k1", p["k1"], "N/m"),
                         RealParameter("d1", p["d1"], "N.s/m"), RealParameter("x10", p["x10"], "m")],
        states=["x1", "v1"], default_experiment=_EXPERIMENT)


def mass2_model(p=P):
    return CModel(
        name="mass2", description="mass 2 on a spring, with the coupling spring and damper",
        c_sources=[("mass2.c", MASS2_C)],
        inputs=[Signal("x1", 1, "m", "position of mass 1"),
                Signal("v1", 1, "m/s", "velocity of mass 1")],
        outputs=[Signal("F", 1, "N", "coupling force on mass 1")],
        real_parameters=[RealParameter("m2", p["m2"], "kg"), RealParameter("k2", p["k2"], "N/m"),
                         RealParameter("d2", p["d2"], "N.s/m"), RealParameter("kc", p["kc"], "N/m"),
                         RealParameter("dc", p["dc"], "N.s/m"), RealParameter("x20", p["x20"], "m")],
        states=["x2", "v2"], default_experiment=_EXPERIMENT)


def build(out_dir):
    """{"mass1": path, "mass2": path}: both FMUs (FMI 2, Co-Simulation) built in out_dir."""
    from cosim.fmi.export import export_fmu
    return {name: str(export_fmu(model(), f"{out_dir}/{name}.fmu", 2, "cs"))
            for name, model in (("mass1", mass1_model), ("mass2", mass2_model))}


def diagram(paths, step):
    """The two FMUs wired force/displacement at the communication step `step` (s)."""
    d = Diagram("two_mass")
    d.add(FMU("mass1", path=paths["mass1"], step=step))
    d.add(FMU("mass2", path=paths["mass2"], step=step))
    d.connect("mass2.F", "mass1.F")
    d.connect("mass1.x1", "mass2.x1")
    d.connect("mass1.v1", "mass2.v1")
    return d


def reference(t, p=P):
    """Exact x1(t) of the coupled linear system."""
    m1, m2, kc, dc = p["m1"], p["m2"], p["kc"], p["dc"]
    A = np.array([[0, 1, 0, 0],
                  [-(p["k1"] + kc) / m1, -(p["d1"] + dc) / m1, kc / m1, dc / m1],
                  [0, 0, 0, 1],
                  [kc / m2, dc / m2, -(p["k2"] + kc) / m2, -(p["d2"] + dc) / m2]])
    X0 = np.array([p["x10"], 0.0, p["x20"], 0.0])
    return np.array([(expm(A * s) @ X0)[0] for s in np.asarray(t)])
