"""The exported FMUs' Co-Simulation integrator across doSteps (fmus/templates/instance.c): the
step size a doStep starts with after an input jump."""
import shutil

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from cosim.fmi.cmodel import CModel, RealParameter, Signal
from cosim.fmi.export import export_fmu

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

LAG_C = r"""
#include "model.h"
/* x' = lam (u - x), exact partials; the outputs: x and how often the partials were taken */
static int jacobians;
void model_initial_state(const double *rp, const int *ip, double *x0) { (void)rp; (void)ip; x0[0] = 1.0; }
void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {
    (void)t; (void)ip; dx[0] = rp[0] * (u[0] - x[0]);
}
void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {
    (void)t; (void)u; (void)rp; (void)ip; y[0] = x[0]; y[1] = jacobians;
}
void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip,
                            double *z) {
    (void)t; (void)x; (void)u; (void)rp; (void)ip; (void)z;
}
void model_jacobian(double t, const double *x, const double *u, const double *rp, const int *ip, double *J) {
    (void)t; (void)x; (void)u; (void)ip; jacobians++;
    J[0] = 1.0; J[1] = 0.0; J[2] = -rp[0]; J[3] = rp[0];      /* rows y, dx; columns x, u */
}
"""


def test_after_an_input_jump_a_do_step_starts_as_the_last_one_after_a_jump_did(tmp_path):
    """A fast lag (3000 /s) under an input that jumps by 1e-4 at every 1 ms point: the jump's
    transient dies away inside the doStep and the step size grows; the next doStep starts
    with the size that followed the first step after the last jump, not with the grown one,
    so its first step is not rejected: no Jacobian but the one every 20 steps (before: one
    each doStep, taken again after the rejection), and x on the exact solution."""
    lam, h = 3e3, 1e-3
    model = CModel("lag", "x' = lam (u - x)", [("lag.c", LAG_C)], inputs=[Signal("u")],
                   outputs=[Signal("x_out"), Signal("jacobians")],
                   real_parameters=[RealParameter("lam", lam, "1/s")], states=["x"], jacobian=True)
    path = str(export_fmu(model, tmp_path / "lag.fmu", 2, "cs"))
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path, str(tmp_path / "lag")),
                      modelIdentifier="lag", instanceName="lag")
    slave.instantiate()
    slave.setupExperiment(tolerance=1e-6, startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    x, counts = 1.0, []
    for k in range(40):
        u = 1.0 + 1e-4 * (k % 2)
        slave.setReal([vr["u"]], [u])
        slave.doStep(k * h, h)
        x = u + (x - u) * np.exp(-lam * h)
        value, jacobians = slave.getReal([vr["x_out"], vr["jacobians"]])
        assert value == pytest.approx(x, abs=2e-6)
        counts.append(jacobians)
    slave.terminate()
    slave.freeInstance()
    assert counts[-1] - counts[9] <= 10, np.diff(counts)         # 30 doSteps: before, 30
