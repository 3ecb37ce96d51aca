"""The master's pass in one compiled call (cosim.fmi.passes) against the Python pass, row by
row: on the robot's Co-Simulation FMU in the line move (implicit Newton: the FMU's state set
back before each repeated pass, value and slope of its inputs) and on a pair of cfmu.py gains
with direct feedthrough around a native integrator (explicit Gauss-Seidel: the second FMU
sees the first one's new outputs); a case outside it (Jacobi order) runs the Python pass."""
import os
import shutil

import numpy as np
import pytest

import cosim
from cosim.diagram import Diagram
from cosim.fmi import passes
from cosim.fmi.block import FMU
from cosim.fmi.export import block_c_model, export_fmu
from cosim_blocks.continuous import Integrator
from cosim_blocks.discrete import ZeroOrderHold
from tests.fmi.cfmu import build, gain

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
DIAGRAMS = os.path.join(os.path.dirname(__file__), "..", "..", "diagrams")
GAIN_C, GAIN_VARS = gain(1.0)


@pytest.fixture(scope="module")
def robot_fmu(tmp_path_factory):
    base = cosim.load(os.path.join(DIAGRAMS, "joint_step_ff.toml"))
    out = tmp_path_factory.mktemp("robot_cs")
    return str(export_fmu(block_c_model(base.blocks["robot"], "robot"), out / "robot.fmu"))


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def gain_fmu(tmp_path_factory, request):
    return build(tmp_path_factory.mktemp(f"gain{request.param}"), "Gain", request.param, GAIN_C,
                 GAIN_VARS, me=False)


def both(monkeypatch, simulate, compiled_part=None):
    """(the run with the compiled pass, the same with the Python pass); compiled_part: the
    class whose `usable` is turned off for the second run (default passes.CompiledPass)."""
    compiled = simulate()
    with monkeypatch.context() as m:
        m.setattr(compiled_part or passes.CompiledPass, "usable",
                  staticmethod(lambda run: False))
        python = simulate()
    return compiled, python


def assert_same(compiled, python):
    np.testing.assert_array_equal(compiled.time, python.time)
    for name in compiled.columns:
        np.testing.assert_allclose(compiled[name], python[name], rtol=1e-10, atol=1e-12,
                                   err_msg=name)
    for key in ("coupling_iterations", "macro_steps", "rollbacks", "rhs_evaluations"):
        assert compiled.info[key] == python.info[key], key
    assert python.info["passes"] == {"compiled": 0, "python": python.info["coupling_iterations"]}


def test_the_compiled_pass_gives_the_python_pass_on_the_robot(robot_fmu, monkeypatch):
    """The line move's first second at 1 ms (the move starts at 0.5 s), implicit Newton to a
    residual of 1e-9 (repeated passes): all passes compiled but the first step's (no RK45
    step yet) and the one with the planner's time event."""
    def simulate():
        d = cosim.load(os.path.join(DIAGRAMS, "trajectory_ab_fmu.toml"),
                       {"robot.path": robot_fmu, "robot.interface": "cs", "robot.step": 1e-3})
        return d.simulate(t_end=1.0, rtol=1e-6, atol=1e-9,
                          coupling={"scheme": "implicit", "iteration": "newton",
                                    "tolerance": 1e-9})
    compiled, python = both(monkeypatch, simulate)
    assert_same(compiled, python)
    ran = compiled.info["passes"]
    assert 0 < ran["python"] <= 3 and ran["compiled"] > 0.99 * compiled.info["coupling_iterations"]
    assert compiled.info["rollbacks"] > 0 and np.ptp(compiled["robot.qa[1]"]) > 1e-3


def gains(path, coupling, solver="RK45", hold=None, **options):
    """x' = 2 (-x) through two gain FMUs in a row (g1: -1, g2: 2; steps of 20 ms), x(0) = 1:
    x = exp(-2 t); hold: the period of a zero-order hold "zoh" sampling x (s; None: none);
    options: simulate's (default t_end 1 s, output_interval 10 ms)."""
    d = Diagram("gains")
    d.add(Integrator("int", x0=1.0))
    if hold is not None:
        d.add(ZeroOrderHold("zoh", period=hold))
        d.connect("int.y", "zoh.u")
    d.add(FMU("g1", path=path, step=0.02, start={"k": -1.0}))
    d.add(FMU("g2", path=path, step=0.02, start={"k": 2.0}))
    d.connect("int.y", "g1.u")
    d.connect("g1.y", "g2.u")
    d.connect("g2.y", "int.u")
    return d.simulate(coupling=coupling, solver=solver, rtol=1e-8, atol=1e-10,
                      **{"t_end": 1.0, "output_interval": 0.01, **options})


def test_the_compiled_pass_gives_the_python_pass_on_a_pair_of_feedthrough_fmus(gain_fmu,
                                                                              monkeypatch):
    coupling = {"scheme": "explicit", "order": "gauss-seidel", "extrapolation": "linear"}
    compiled, python = both(monkeypatch, lambda: gains(gain_fmu, coupling))
    assert_same(compiled, python)
    assert compiled.info["passes"]["compiled"] > 0.9 * compiled.info["coupling_iterations"]
    np.testing.assert_allclose(compiled["int.y"], np.exp(-2 * compiled.time), atol=2e-3)


def test_jacobi_order_runs_the_python_pass(gain_fmu):
    r = gains(gain_fmu, {"scheme": "explicit", "order": "jacobi", "extrapolation": "linear"})
    assert r.info["passes"] == {"compiled": 0, "python": r.info["coupling_iterations"]}
    np.testing.assert_allclose(r["int.y"], np.exp(-2 * r.time), atol=2e-2)
