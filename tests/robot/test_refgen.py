"""ReferenceGenerator block (5.1-5.4)."""
import numpy as np
import pytest

from cosim_blocks.robot import dynamics as dy
from cosim_blocks.robot.parameters import PARAM_INDEX, default_vector
from cosim_blocks.robot.refgen import ReferenceGenerator
from cosim_blocks.sources import Ramp, Step
from cosim.diagram import Diagram
from cosim.registry import resolve

P = default_vector()


def plant_rest_qm(qa, p=P):
    x0 = np.empty(12)
    dy.equilibrium(np.asarray(qa, float), p, x0)
    return x0[6:9]


def test_ports_and_initial_equilibrium():
    qa0 = np.radians([5.0, 40.0, -30.0])
    refgen = ReferenceGenerator("refgen", qa_ref0=list(qa0))
    assert resolve("ReferenceGenerator") is ReferenceGenerator
    assert [(p.name, p.unit, p.feedthrough) for p in refgen.outputs] == [
        ("qm_ref", "rad", ()), ("qad_ref", "rad/s", ("qa_ref",)), ("qadd_ref", "rad/s2", ("qa_ref",))]
    assert refgen.n_states == 9
    qm_ref, qad_ref, qadd_ref = refgen.output(0.0, refgen.x0, refgen.d0, (qa0,))
    np.testing.assert_allclose(qm_ref, plant_rest_qm(qa0), rtol=1e-14)
    np.testing.assert_array_equal(qad_ref, 0.0)
    np.testing.assert_allclose(refgen.derivative(0.0, refgen.x0, refgen.d0, (qa0,)), 0.0, atol=1e-9)


def test_kernel_is_the_dynamics_function():
    refgen = ReferenceGenerator("refgen", alpha=0.02)
    w = np.linspace(0.1, 0.9, 9)
    qa = np.array([0.2, 0.4, -0.1])
    expected = np.empty(9)
    dy.refgen_derivatives(w, qa, 0.02, P, expected)
    np.testing.assert_array_equal(refgen.derivative(0.0, w, refgen.d0, (qa,)), expected)


def test_own_model_copy():
    refgen = ReferenceGenerator("refgen", scales={"m2": 1.25})
    assert refgen.p_robot[PARAM_INDEX["m2"]] == pytest.approx(1.25 * 1.06)
    heavy = default_vector()
    heavy[PARAM_INDEX["m2"]] *= 1.25
    np.testing.assert_allclose(refgen.x0[6:9], plant_rest_qm(np.zeros(3), heavy) * 0.5, rtol=1e-14)


def _run(source, t_end):
    diagram = Diagram("refgen test")
    diagram.add(source)
    diagram.add(ReferenceGenerator("refgen"))
    diagram.connect(f"{source.name}.y", "refgen.qa_ref")
    diagram.log("refgen.qm_ref", "refgen.qad_ref", "refgen.qadd_ref")
    return diagram.simulate(t_end=t_end, solver="LSODA", rtol=1e-8, atol=1e-10, output_interval=0.01)


def test_step_settles_at_the_plant_equilibrium():
    target = np.radians([50.0, 20.0, 40.0])
    result = _run(Step("ref", step_time=0.1, initial=[0.0, 0.0, 0.0], final=list(target)), 1.0)
    np.testing.assert_allclose(result["refgen.qm_ref"][0], plant_rest_qm(np.zeros(3)), rtol=1e-12)
    np.testing.assert_allclose(result["refgen.qm_ref"][-1], plant_rest_qm(target), atol=1e-7)
    np.testing.assert_allclose(result["refgen.qad_ref"][-1], 0.0, atol=1e-6)


def test_ramp_speed_estimate():
    slope = np.array([0.5, -0.2, 0.3])
    result = _run(Ramp("ref", slope=list(slope), start_time=0.0, initial=[0.0, 0.0, 0.0]), 0.3)
    np.testing.assert_allclose(result["refgen.qad_ref"][-1], slope, rtol=1e-6)
    np.testing.assert_allclose(result["refgen.qadd_ref"][-1], 0.0, atol=1e-4)
