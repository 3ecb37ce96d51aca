"""Exported Co-Simulation FMUs take input derivatives: FMI 2 fmi2SetRealInputDerivatives
(order 1, canInterpolateInputs) and give the first derivatives of their outputs
(fmi2GetRealOutputDerivatives, maxOutputDerivativeOrder 1), FMI 3 intermediate update (providesIntermediateUpdate, the
inputs intermediateUpdate="true": inside doStep the FMU asks the importer for its inputs at
each new time it evaluates the model at). The exported model is an integrator y = int u, so
that a ramp input u = a + b t gives y = a t + b t^2 / 2 exactly."""
import shutil

import fmpy
import numpy as np
import pytest
from fmpy import extract
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

import cosim
from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim.fmi.export import export_blocks
from cosim_blocks.sources import Ramp

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
A, B = 1.0, 2.0        # u = A + B t
H = 0.1                # s

DIAGRAM = """
connections = ["src.y -> integral.u"]
log = ["integral.y"]
[simulation]
t_end = 1.0
[blocks.src]
type = "Sine"
[blocks.integral]
type = "Integrator"
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("input_derivatives")
    path = out / "integral.toml"
    path.write_text(DIAGRAM)
    d = cosim.load(str(path))
    return {fmi: str(export_blocks(d, ["integral"], out / f"integral{fmi}.fmu", fmi=str(fmi), interface="cs"))
            for fmi in (2, 3)}


def exact(t):
    return A * t + B * t * t / 2


def refs(path):
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return md, vr["integral.u"], vr["integral.y"]


def test_fmi2_capabilities_are_declared(fmus):
    cs = fmpy.read_model_description(fmus[2]).coSimulation
    assert cs.canInterpolateInputs and cs.maxOutputDerivativeOrder == 1


def test_fmi2_an_input_ramp_is_integrated_exactly_and_rolled_back_with_the_state(fmus):
    md, u, y = refs(fmus[2])
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmus[2]), modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([u], [A])
    s.setRealInputDerivatives([u], [1], [B])
    state = s.getFMUstate()
    s.doStep(0.0, H)
    assert s.getReal([y])[0] == pytest.approx(exact(H), rel=1e-12, abs=1e-14)
    s.doStep(H, H)                     # not set again: the input goes on along its ramp
    assert s.getReal([u])[0] == pytest.approx(A + 2 * H * B, rel=1e-14)
    assert s.getReal([y])[0] == pytest.approx(exact(2 * H), rel=1e-12, abs=1e-14)
    s.setFMUstate(state)               # the derivative is part of the FMU state
    s.doStep(0.0, H)
    assert s.getReal([y])[0] == pytest.approx(exact(H), rel=1e-12, abs=1e-14)
    # the output's first derivative y' = u(t) at the communication point, order 2 refused
    assert s.getRealOutputDerivatives([y], [1])[0] == pytest.approx(A + B * H, rel=1e-8)
    with pytest.raises(Exception, match="fmi2GetRealOutputDerivatives"):
        s.getRealOutputDerivatives([y], [2])
    with pytest.raises(Exception, match="fmi2SetRealInputDerivatives"):
        s.setRealInputDerivatives([u], [2], [1.0])
    s.terminate()
    s.freeInstance()


def test_fmi3_the_fmu_asks_for_its_inputs_inside_the_step(fmus):
    md, u, y = refs(fmus[3])
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmus[3]), modelIdentifier=md.coSimulation.modelIdentifier)
    times = []

    def update(env, t, set_requested, get_allowed, finished, can_return_early, early, early_time):
        assert set_requested and not get_allowed and not can_return_early
        times.append(t)
        s.setFloat64([u], [A + B * t])

    s.instantiate(intermediateUpdate=update, requiredIntermediateVariables=[u])
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    s.setFloat64([u], [A])
    s.doStep(0.0, H)
    s.setFloat64([u], [A + B * H])
    assert s.getFloat64([y])[0] == pytest.approx(exact(H), rel=1e-12, abs=1e-14)
    assert times and min(times) >= 0.0 and max(times) <= H and len(set(times)) == len(times)
    s.terminate()
    s.freeInstance()


def test_fmi3_without_the_callback_the_input_is_held(fmus):
    md, u, y = refs(fmus[3])
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmus[3]), modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    s.setFloat64([u], [A])
    s.doStep(0.0, H)
    assert s.getFloat64([y])[0] == pytest.approx(A * H, rel=1e-12)


def test_an_fmpy_loop_and_the_master_use_the_input_derivatives_alike(fmus):
    """fmpy's FMU2Slave stepped with the ramp's value and slope at each communication point,
    and our master (explicit, Gauss-Seidel: the FMU gets the best linear fit of its input over each
    step) on a Ramp block: both integrate the ramp exactly, row by row. (fmpy.simulate_fmu's
    set_input_derivatives cannot be the reference: fmpy 0.3 allocates its derivative buffer
    for exactly 9 inputs and fails on any other number.)"""
    md, u, y = refs(fmus[2])
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmus[2]), modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    times, theirs = np.arange(11) * H, [0.0]
    for t in times[:-1]:
        s.setReal([u], [A + B * t])
        s.setRealInputDerivatives([u], [1], [B])
        s.doStep(t, H)
        theirs.append(s.getReal([y])[0])
    s.terminate()
    s.freeInstance()
    d = Diagram("ramp")
    d.add(Ramp("src", slope=B, initial=A))
    d.add(FMU("fmu", path=fmus[2], step=H))
    d.connect("src.y", "fmu.integral.u")
    d.log("fmu.integral.y")
    ours = d.simulate(t_end=1.0, coupling={"scheme": "explicit", "order": "gauss-seidel"},
                      output_interval=H, rtol=1e-9, atol=1e-12)
    assert np.allclose(theirs, exact(times), rtol=1e-12, atol=1e-14)
    assert np.allclose(ours.time, times, atol=1e-12)
    assert np.allclose(ours["fmu.integral.y"], theirs, rtol=1e-9, atol=1e-12)
