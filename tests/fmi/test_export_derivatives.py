"""Exported FMUs provide directional derivatives (fmus/templates/directional.c): for a single
block (the robot), a subsystem and a whole diagram (--all), FMI 2 and 3, Model Exchange and
Co-Simulation, fmi*GetDirectionalDerivative through fmpy against central differences the
test takes through the FMI API, and the robot's against the exact Jacobian kernel of the
robot block (blocks/robot/dynamics.py)."""
import ctypes
import os
import shutil
from concurrent.futures import ThreadPoolExecutor

import fmpy
import numpy as np
import pytest
from fmpy import extract
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

import cosim
from cosim.fmi.export import block_c_model, export_blocks, export_fmu
from tests.fmi.test_diagram_export import SUBSYSTEM_DIAGRAM

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
JOINT = os.path.join(ROOT, "diagrams", "joint_step_ff.toml")
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
KINDS = ("robot", "pi", "all")
TAU = [0.2, -0.4, 0.1]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """{(kind, fmi): path}: the robot block, the PI subsystem and the whole joint step."""
    out = tmp_path_factory.mktemp("derivatives")
    pi_loop = out / "pi_loop.toml"
    pi_loop.write_text(SUBSYSTEM_DIAGRAM)
    joint = cosim.load(JOINT)
    jobs = {}
    for fmi in (2, 3):
        jobs[("robot", fmi)] = lambda fmi=fmi: export_fmu(block_c_model(joint.blocks["robot"], "robot"),
                                                          out / f"robot{fmi}.fmu", fmi)
        jobs[("pi", fmi)] = lambda fmi=fmi: export_blocks(cosim.load(str(pi_loop)), ["ctrl"],
                                                          out / f"pi{fmi}.fmu", fmi=str(fmi))
        jobs[("all", fmi)] = lambda fmi=fmi: export_blocks(joint, None, out / f"all{fmi}.fmu", fmi=str(fmi))
    with ThreadPoolExecutor(2) as pool:
        futures = {key: pool.submit(job) for key, job in jobs.items()}
        return {key: str(f.result()) for key, f in futures.items()}


class Instance:
    """An fmpy instance of an exported FMU, initialized, with the refs of its unknowns
    (outputs, state derivatives) and knowns (states, inputs)."""

    def __init__(self, path, fmi, interface):
        md = fmpy.read_model_description(path)
        cls = {(2, "me"): FMU2Model, (2, "cs"): FMU2Slave, (3, "me"): FMU3Model, (3, "cs"): FMU3Slave}
        ident = (md.modelExchange if interface == "me" else md.coSimulation).modelIdentifier
        self.fmu = cls[(fmi, interface)](unzipDirectory=extract(path), modelIdentifier=ident,
                                               guid=md.guid)
        self.fmi, self.interface = fmi, interface
        self.fmu.instantiate()
        if fmi == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        self.inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        self.set = self.fmu.setReal if fmi == 2 else self.fmu.setFloat64
        self.get = self.fmu.getReal if fmi == 2 else self.fmu.getFloat64
        self.set(self.inputs, [TAU[k % 3] * (k + 1) for k in range(len(self.inputs))])
        self.fmu.exitInitializationMode()
        if interface == "me" and fmi == 2:
            self.fmu.enterContinuousTimeMode()
        self.derivatives = [d.variable.valueReference for d in md.derivatives]
        self.states = [d.variable.derivative.valueReference for d in md.derivatives]
        self.outputs = [v.valueReference for v in md.modelVariables
                        if v.causality == "output" and v.valueReference not in self.states]
        self.unknowns = self.outputs + self.derivatives
        self.knowns = self.states + self.inputs

    def directional(self):
        """[d unknowns / d knowns] column by column from the FMU's directional derivatives."""
        columns = []
        for vr in self.knowns:
            if self.fmi == 2:
                columns.append(self.fmu.getDirectionalDerivative(self.unknowns, [vr], [1.0]))
            else:
                columns.append(self.fmu.getDirectionalDerivative(self.unknowns, [vr], [1.0], len(self.unknowns)))
        return np.array(columns).T

    def differences(self):
        """The same by central differences through the Model Exchange API (set the states and
        inputs, get the derivatives and outputs), step 1e-5."""
        x0, u0 = np.array(self.get(self.states)), np.array(self.get(self.inputs))
        columns = []
        for j in range(len(self.knowns)):
            sides = []
            for sign in (1.0, -1.0):
                v = np.concatenate([x0, u0])
                h = 1e-5 * max(1.0, abs(v[j]))
                v[j] += sign * h
                self.set_point(v[:x0.size], v[x0.size:])
                sides.append(np.array(self.get(self.unknowns)))
            columns.append((sides[0] - sides[1]) / (2 * h))
        self.set_point(x0, u0)
        return np.array(columns).T

    def set_point(self, x, u):
        if x.size:
            x = np.ascontiguousarray(x, dtype=float)
            self.fmu.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), x.size)
        if u.size:
            self.set(self.inputs, list(u))


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("kind", KINDS)
def test_directional_derivatives_agree_with_differences_me_and_cs(fmus, kind, fmi):
    me = Instance(fmus[(kind, fmi)], fmi, "me")
    cs = Instance(fmus[(kind, fmi)], fmi, "cs")
    reference = me.differences()
    scale = np.maximum(1.0, np.abs(reference))
    assert reference.shape == (len(me.unknowns), len(me.knowns)) and np.any(reference != 0.0)
    for inst in (me, cs):
        A = inst.directional()
        assert np.all(np.abs(A - reference) <= 1e-5 * scale), (inst.interface, np.max(np.abs(A - reference)))


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_robot_fmus_derivatives_are_the_blocks_exact_jacobian(fmus, fmi):
    """d der(x)/d [x, tau] against the robot block's Jacobian kernel (the numba plant's
    analytic Jacobian, blocks/robot/dynamics.py), away from the equilibrium."""
    block = cosim.load(JOINT).blocks["robot"]
    kernel = block.kernel()
    inst = Instance(fmus[("robot", fmi)], fmi, "me")
    x = np.array(inst.get(inst.states)) + 0.05 * np.sin(np.arange(block.n_states) + 1.0)
    tau = np.array(inst.get(inst.inputs))
    inst.set_point(x, tau)
    ny = sum(o.size for o in block.outputs)
    A = np.zeros((ny + block.n_states, block.n_states + tau.size))
    kernel.jacobian(0.0, x, block.d0.copy(), tau, kernel.params, A)
    exact = A[ny:]
    fmu = inst.directional()[len(inst.outputs):]
    assert np.max(np.abs(fmu - exact) / np.maximum(1.0, np.abs(exact))) < 1e-6


def test_a_known_that_is_not_a_state_or_input_is_refused(fmus):
    inst = Instance(fmus[("robot", 2)], 2, "me")
    parameter = next(v.valueReference for v in fmpy.read_model_description(fmus[("robot", 2)]).modelVariables
                     if v.causality == "parameter")
    with pytest.raises(Exception, match="fmi2GetDirectionalDerivative"):
        inst.fmu.getDirectionalDerivative(inst.unknowns, [parameter], [1.0])


def test_the_importer_takes_the_robot_fmus_directional_derivatives(fmus):
    """The exported robot in the joint step, Model Exchange with BDF: the plan's Jacobian
    columns of the FMU come from its directional derivatives (result.info), the result
    near the native block's."""
    t_end = 0.3
    native = cosim.load(JOINT).simulate(t_end=t_end, solver="BDF", rtol=1e-8, atol=1e-10)
    d = cosim.load(os.path.join(ROOT, "diagrams", "joint_step_ff_fmu.toml"), {"robot.path": fmus[("robot", 2)]})
    r = d.simulate(t_end=t_end, solver="BDF", rtol=1e-8, atol=1e-10)
    assert r.info["fmu_jacobian"] == {"robot": "directional derivatives"}
    assert np.max(np.abs(r["robot.qa"] - native["robot.qa"])) < 1e-6
