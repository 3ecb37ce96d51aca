"""The master's macro steps in one compiled call (cosim.fmi.macro) against the Python loop, row
by row and statistic by statistic: on the robot's Co-Simulation FMU in the line move (explicit,
fixed-point and Newton; the planner's time event at 0.5 s hands a step to Python; Newton of one
pass does not converge in some steps: rolled back, the FMU's state set back, and halved in
Python) and on a pair of cfmu.py gains around a native integrator (explicit; fixed-point and
Newton where the FMUs get and set their state; a sampled block's hits hand steps to Python)."""
import os

import numpy as np
import pytest

import cosim
from cosim.fmi import macro
from tests.fmi.cfmu import build
from tests.fmi.test_master_pass import (DIAGRAMS, GAIN_C, GAIN_VARS, gain_fmu, gains,  # noqa: F401
                                        robot_fmu)
from tests.fmi.test_master_pass import both as pass_and_python

STATS = ("macro_steps", "coupling_iterations", "rollbacks", "rejected_steps",
         "unconverged_steps", "rhs_evaluations", "passes", "native_intervals")


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def saving_gain_fmu(tmp_path_factory, request):
    """The gain FMU declaring canGetAndSetFMUstate (a copy of the instance)."""
    return build(tmp_path_factory.mktemp(f"saving{request.param}"), "Gain", request.param,
                 GAIN_C, GAIN_VARS, me=False, state=True)


def both(monkeypatch, simulate):
    """(the run with the compiled macro loop, the same with Python's)."""
    return pass_and_python(monkeypatch, simulate, macro.MacroLoop)


def assert_same(compiled, python):
    np.testing.assert_array_equal(compiled.time, python.time)
    for name in compiled.columns:
        np.testing.assert_allclose(compiled[name], python[name], rtol=1e-10, atol=1e-12,
                                   err_msg=name)
    assert set(compiled.info) == set(python.info)
    for key in STATS:
        assert compiled.info[key] == python.info[key], key
    assert np.isclose(compiled.info["coupling_residual"], python.info["coupling_residual"],
                      rtol=1e-6, atol=1e-15)
    steps = python.info["macro_steps"]
    assert python.info["macro_loop"] == {"compiled": 0, "python": steps}
    assert sum(compiled.info["macro_loop"].values()) == steps


@pytest.mark.parametrize("coupling", [
    {"scheme": "explicit", "order": "gauss-seidel", "extrapolation": "linear"},
    {"scheme": "implicit", "iteration": "fixed-point", "tolerance": 1e-9},
    {"scheme": "implicit", "iteration": "newton", "tolerance": 1e-9},
    {"scheme": "implicit", "iteration": "newton", "tolerance": 1e-9, "max_iterations": 1}],
    ids=["explicit", "fixed-point", "newton", "newton-unconverged"])
def test_the_compiled_macro_loop_gives_the_python_loop_on_the_robot(robot_fmu, monkeypatch,
                                                                   coupling):
    """The line move to 0.6 s at 1 ms (the move starts at 0.5 s, a time event of the planner's:
    that step is Python's, the first one too: no RK45 step yet)."""
    def simulate():
        d = cosim.load(os.path.join(DIAGRAMS, "trajectory_ab_fmu.toml"),
                       {"robot.path": robot_fmu, "robot.interface": "cs", "robot.step": 1e-3})
        return d.simulate(t_end=0.6, rtol=1e-6, atol=1e-9, coupling=coupling)
    compiled, python = both(monkeypatch, simulate)
    assert_same(compiled, python)
    loop = compiled.info["macro_loop"]
    if coupling.get("max_iterations") == 1:     # a step rejected: Python's, and its halves
        rejected = compiled.info["rejected_steps"]
        assert rejected > 10 and 10 < loop["python"] <= rejected + 3
    else:
        assert 0 < loop["python"] <= 3 and compiled.info["rejected_steps"] == 0
    assert loop["compiled"] > 0.8 * compiled.info["macro_steps"]
    if coupling["scheme"] == "implicit":
        assert compiled.info["rollbacks"] > 0
    assert np.ptp(compiled["robot.qa[1]"]) > 1e-4


@pytest.mark.parametrize("coupling", [
    {"scheme": "implicit", "iteration": "fixed-point", "tolerance": 1e-10},
    {"scheme": "implicit", "iteration": "newton", "tolerance": 1e-10}],
    ids=["fixed-point", "newton"])
def test_the_compiled_macro_loop_gives_the_python_loop_on_a_pair_of_fmus(saving_gain_fmu,
                                                                        monkeypatch, coupling):
    """Both gains iterate (their states set back before each repeated pass): all steps but the
    first (no RK45 step yet) compiled, the same passes and rollbacks."""
    compiled, python = both(monkeypatch, lambda: gains(saving_gain_fmu, coupling))
    assert_same(compiled, python)
    assert compiled.info["macro_loop"]["python"] == 1
    assert compiled.info["rollbacks"] > 0 and compiled.info["unconverged_steps"] == 0
    np.testing.assert_allclose(compiled["int.y"], np.exp(-2 * compiled.time), atol=1e-3)


def test_a_sampled_block_hands_its_steps_to_python(gain_fmu, monkeypatch):
    """A zero-order hold on the integrator every 100 ms (5 macro steps): the step ending at
    each of its hits is Python's, the others compiled."""
    def simulate():
        return gains(gain_fmu, {"scheme": "explicit", "order": "gauss-seidel",
                                "extrapolation": "quadratic"}, hold=0.1)
    compiled, python = both(monkeypatch, simulate)
    assert_same(compiled, python)
    loop = compiled.info["macro_loop"]
    assert loop["python"] >= 10 and loop["compiled"] >= 30
    np.testing.assert_allclose(compiled["int.y"], np.exp(-2 * compiled.time), atol=2e-3)


