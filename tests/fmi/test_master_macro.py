"""The master's macro steps in one compiled call (cosim.fmi.macro) against the Python loop, row
by row and statistic by statistic: on the robot's Co-Simulation FMU in the line move (explicit,
fixed-point and Newton; the planner's time event at 0.5 s hands a step to Python) and on a pair
of cfmu.py gains around a native integrator (explicit; a sampled block's hits, and a coupling
that does not converge, hand steps to Python)."""
import os

import numpy as np
import pytest

import cosim
from cosim.fmi import macro
from tests.fmi.test_master_pass import DIAGRAMS, gain_fmu, gains, robot_fmu  # noqa: F401

STATS = ("macro_steps", "coupling_iterations", "rollbacks", "rejected_steps",
         "unconverged_steps", "rhs_evaluations", "passes", "native_intervals")


def both(monkeypatch, simulate):
    """(the run with the compiled macro loop, the same with Python's)."""
    compiled = simulate()
    with monkeypatch.context() as m:
        m.setattr(macro.MacroLoop, "usable", staticmethod(lambda run: False))
        python = simulate()
    return compiled, python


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
    {"scheme": "implicit", "iteration": "newton", "tolerance": 1e-9}],
    ids=["explicit", "fixed-point", "newton"])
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
    assert 0 < loop["python"] <= 3 and loop["compiled"] > 590
    if coupling["scheme"] == "implicit":
        assert compiled.info["rollbacks"] > 0
    assert np.ptp(compiled["robot.qa[1]"]) > 1e-4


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


