"""The master's native part between its nodes with the run's stiff one-step method
(cosim.fmi.driven): on the joint step with the robot's CS FMU auto picks ROS34PW2 as it does
for the hold (the reference generator's -1e4 1/s mode), the compiled pass gives the Python
pass's rows with it (its Jacobian kept across nodes, steps and rolled-back passes), the
result stays within the methods' tolerance of RK45's between the nodes with a third of its
right-hand sides, and an interval the compiled code cannot take runs Radau."""
import os
import shutil

import numpy as np
import pytest

import cosim
from cosim.fmi import driven
from tests.fmi.test_master_pass import (DIAGRAMS, assert_same, both, gain_fmu,  # noqa: F401
                                        gains, robot_fmu)

EXPLICIT = {"scheme": "explicit", "order": "gauss-seidel", "extrapolation": "linear"}

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
NEWTON = {"scheme": "implicit", "iteration": "newton"}


def joint_step(path, t_end=0.3, coupling=NEWTON, **options):
    d = cosim.load(os.path.join(DIAGRAMS, "joint_step_ff_fmu.toml"),
                   {"robot.path": path, "robot.interface": "cs", "robot.step": 1e-3})
    return d.simulate(t_end=t_end, coupling=coupling, **({"rtol": 1e-6, "atol": 1e-9} | options))


def max_qa(a, b):
    return max(float(np.max(np.abs(a[f"robot.qa[{j}]"] - b[f"robot.qa[{j}]"])))
               for j in (1, 2, 3))


@pytest.mark.parametrize("coupling", [NEWTON, NEWTON | {"step_control": True,
                                                        "extrapolation": "linear"}],
                         ids=["newton", "step_control"])
def test_the_compiled_pass_gives_the_python_pass_with_ros34pw2(robot_fmu,  # noqa: F811
                                                               monkeypatch, coupling):
    compiled, python = both(monkeypatch, lambda: joint_step(
        robot_fmu, coupling=coupling, solver="ROS34PW2", rtol=1e-4 if len(coupling) > 2 else 1e-6))
    assert_same(compiled, python)
    for r in (compiled, python):
        assert r.info["between_nodes"] == "compiled ROS34PW2"
        assert r.info["native_intervals"]["scipy"] == 0
        assert 0 < r.info["jacobian_evaluations"] < r.info["coupling_iterations"]   # kept
    assert compiled.info["jacobian_evaluations"] == python.info["jacobian_evaluations"]
    assert compiled.info["passes"]["compiled"] == compiled.info["coupling_iterations"]
    if len(coupling) > 2:                           # rolled back and repeated exactly
        assert compiled.info["rollbacks"] > 0


def test_the_joint_step_newton_case_against_rk45_between_the_nodes(robot_fmu):  # noqa: F811
    """Half the joint step (stiff over the run: auto's ROS34PW2, as the hold's) against RK45
    between the nodes: within the methods' tolerance of each other with a third of the
    right-hand sides; its first half second within it of Radau at rtol 1e-8 (the same
    coupling tolerance)."""
    stiff = joint_step(robot_fmu, t_end=2.5)
    rk45 = joint_step(robot_fmu, t_end=2.5, solver="RK45")
    assert stiff.info["solver"] == "ROS34PW2" and rk45.info["between_nodes"] == "compiled RK45"
    assert stiff.info["macro_steps"] == rk45.info["macro_steps"] == 2500
    assert 0 < max_qa(stiff, rk45) < 1e-6
    assert stiff.info["rhs_evaluations"] < 0.4 * rk45.info["rhs_evaluations"]
    short = joint_step(robot_fmu, t_end=0.5, solver="ROS34PW2")
    tight = joint_step(robot_fmu, t_end=0.5, coupling=NEWTON | {"tolerance": 1e-6},
                       solver="Radau", rtol=1e-8)
    assert tight.info["between_nodes"] == "Radau"
    assert max_qa(short, tight) < 1e-6
    np.testing.assert_allclose(short["robot.qa[1]"], stiff["robot.qa[1]"][:short.time.size],
                               rtol=0, atol=1e-6)


def test_a_native_part_not_stiff_over_the_run_keeps_rk45(robot_fmu):  # noqa: F811
    r = joint_step(robot_fmu, t_end=0.1)          # the fast mode's 1e4 1/s over 0.1 s only
    assert r.info["solver"] == "RK45" and r.info["between_nodes"] == "compiled RK45"
    assert r.info["jacobian_evaluations"] == 0


def test_intervals_the_compiled_code_cannot_take_run_radau(gain_fmu):  # noqa: F811
    """Steps held so short that an interval's rows (one a step, no output grid) do not fit
    the compiled interval's: every interval left to scipy, ROS34PW2's there run by Radau;
    with the output grid the compiled intervals run ROS34PW2."""
    short = 0.005 / (2 * driven.ROWS)             # s: the nodes are 5 ms apart
    bailed = gains(gain_fmu, EXPLICIT, "ROS34PW2", t_end=0.04, max_step=short,
                   output_interval=None)
    compiled = gains(gain_fmu, EXPLICIT, "ROS34PW2")
    for r in (bailed, compiled):
        assert r.info["between_nodes"] == "compiled ROS34PW2"
        np.testing.assert_allclose(r["int.y"], np.exp(-2 * r.time), atol=2e-3)
    assert bailed.info["native_intervals"] == {"compiled": 0, "scipy": 8}
    assert bailed.time.size > 8 * driven.ROWS                  # a row a step
    assert compiled.info["native_intervals"] == {"compiled": 200, "scipy": 0}
    assert compiled.info["jacobian_evaluations"] > 0
