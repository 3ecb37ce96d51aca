"""(e) The exported plant FMU in fmpy: reference generator and controller in numpy, the plant
as the project's native Model-Exchange FMU (FMI 2.0) whose derivatives fmpy fetches from the
compiled C code, one scipy RK45 over all 27 states.

The FMU is built once per process (its gcc build time is this row's cold compile time).
"""
import ctypes
import hashlib
import os
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from .loop_numpy import LoopBlocks

_BUILT = {}


def build_fmu(exp):
    """Path of the plant FMU for the experiment's model switches and start angles, and the build time."""
    from cosim_blocks.robot.parameters import PARAM_NAMES, RobotParameters, load_parameters
    from cosim.fmi.export import export_fmu
    from cosim_fmus.robot.robot_cmodel import robot_c_model_from
    key = (tuple(exp.qa0), exp.motor_form, exp.friction_model, tuple(exp.p))
    if key not in _BUILT:
        parameters = RobotParameters(dict(zip(PARAM_NAMES, map(float, exp.p))), load_parameters().units)
        model = robot_c_model_from(parameters, qa0=exp.qa0, motor_form=exp.motor_form,
                                   friction_model=exp.friction_model, name="robot")
        digest = hashlib.sha1(repr(key).encode()).hexdigest()[:12]
        path = os.path.join(tempfile.gettempdir(), f"cosim-bench-robot-{digest}.fmu")
        t0 = time.perf_counter()
        export_fmu(model, path, fmi_version=2, interface="me")
        _BUILT[key] = (path, time.perf_counter() - t0)
    return _BUILT[key]


class PlantFMU:
    """The plant FMU instantiated in fmpy, in continuous-time mode."""

    def __init__(self, path):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Model
        md = read_model_description(path)
        refs = {v.name: v.valueReference for v in md.modelVariables}
        self.tau_refs = [refs[f"tau[{j}]"] for j in (1, 2, 3)]
        self.nx = md.numberOfContinuousStates
        self.unzipped = extract(path)
        self.fmu = FMU2Model(guid=md.guid, unzipDirectory=self.unzipped,
                             modelIdentifier=md.modelExchange.modelIdentifier, instanceName="robot")
        self.x = np.zeros(self.nx)
        self.dx = np.zeros(self.nx)
        self._px = self.x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._pdx = self.dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.fmu.instantiate()
        self.reset()

    def reset(self):
        fmu = self.fmu
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        while True:
            info = fmu.newDiscreteStates()
            if not info[0]:
                break
        fmu.enterContinuousTimeMode()
        fmu.getContinuousStates(self._px, self.nx)
        return self.x.copy()

    def derivatives(self, t, x, tau):
        self.x[:] = x
        self.fmu.setTime(t)
        self.fmu.setContinuousStates(self._px, self.nx)
        self.fmu.setReal(self.tau_refs, list(tau))
        self.fmu.getDerivatives(self._pdx, self.nx)
        return self.dx.copy()


def runner(exp):
    """A callable that simulates once and returns (final qa (rad), rhs evaluations)."""
    path, _ = build_fmu(exp)
    plant = PlantFMU(path)
    b = LoopBlocks(exp)
    calls = [0]

    def rhs(t, X):
        calls[0] += 1
        x, w, c = X[0:12], X[12:21], X[21:27]
        qa_ref = exp.reference(t)
        qm_ref = b.refgen_out(w, qa_ref)[0]
        tau = b.controller_out(c, qm_ref, x[6:9], qa_ref)
        return np.concatenate([plant.derivatives(t, x, tau), b.refgen_der(w, qa_ref),
                               b.controller_der(c, qm_ref, x[6:9], qa_ref)])

    def run():
        calls[0] = 0
        X0 = np.concatenate([plant.reset(), b.w0(), b.c0()])
        sol = solve_ivp(rhs, (0.0, exp.t_end), X0, method="RK45", rtol=exp.rtol, atol=exp.atol)
        if not sol.success:
            raise RuntimeError(f"FMU loop: {sol.message}")
        return sol.y[0:3, -1].copy(), calls[0]
    return run
