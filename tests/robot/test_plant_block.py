"""FlexibleRobot block: ports, equilibrium start, kernel, stick/slip Coulomb friction in a diagram."""
import numpy as np
import pytest

from cosim_blocks.robot import dynamics as dy
from cosim_blocks.robot.parameters import PARAM_INDEX, default_vector
from cosim_blocks.robot.plant import FlexibleRobot
from cosim_blocks.sources import Constant, Step
from cosim.diagram import Diagram
from cosim.errors import ParameterError
from cosim.registry import resolve

P = default_vector()
QA0 = np.radians([10.0, 30.0, -20.0])


def holding(qa0, p=P):
    tau = np.empty(3)
    dy.gravity_feedforward(np.asarray(qa0, float), p, tau)
    return tau


def test_ports_states_and_registry():
    robot = FlexibleRobot("robot", qa0=list(QA0))
    assert resolve("FlexibleRobot") is FlexibleRobot
    assert [(p.name, p.size, p.unit) for p in robot.inputs] == [("tau", 3, "N.m")]
    assert [(p.name, p.unit, p.feedthrough) for p in robot.outputs] == [
        ("qa", "rad", ()), ("qad", "rad/s", ()), ("qm", "rad", ()), ("qmd", "rad/s", ())]
    assert robot.n_states == 12 and robot.state_names[0] == "qa[1]" and robot.state_names[11] == "qmd[3]"
    x0 = np.empty(12)
    dy.equilibrium(QA0, P, x0)
    np.testing.assert_array_equal(robot.x0, x0)
    qa, qad, qm, qmd = robot.output(0.0, robot.x0, robot.d0, (np.zeros(3),))
    np.testing.assert_array_equal(qa, QA0)
    np.testing.assert_array_equal(qm, x0[6:9])


@pytest.mark.parametrize("motor_form", ["seed", "consistent"])
@pytest.mark.parametrize("friction", ["seed", "viscous", "coulomb"])
def test_kernel_is_the_plant_right_hand_side(motor_form, friction):
    robot = FlexibleRobot("robot", qa0=list(QA0), motor_form=motor_form, friction=friction)
    x = robot.x0 + np.linspace(0.01, 0.12, 12)
    tau = np.array([0.3, -0.2, 0.1])
    expected = np.empty(12)
    dy.plant_derivatives(x, tau, P, {"seed": 0, "consistent": 1}[motor_form],
                         {"viscous": 0, "coulomb": 1, "seed": 2}[friction], robot.d0, expected)
    np.testing.assert_array_equal(robot.derivative(0.0, x, robot.d0, (tau,)), expected)


def test_overrides_and_scales_reach_the_model():
    robot = FlexibleRobot("robot", scales={"m2": 1.25}, overrides={"K1": 50.0})
    assert robot.p_robot[PARAM_INDEX["m2"]] == pytest.approx(1.325)
    assert robot.p_robot[PARAM_INDEX["K1"]] == 50.0
    with pytest.raises(ParameterError, match="block 'robot'.*unknown parameter 'mass2'"):
        FlexibleRobot("robot", scales={"mass2": 1.25})
    with pytest.raises(ParameterError, match="'motor_form'"):
        FlexibleRobot("robot", motor_form="literal")


def _run(tau_block, t_end, **robot_params):
    diagram = Diagram("robot test")
    diagram.add(tau_block)
    diagram.add(FlexibleRobot("robot", qa0=list(QA0), **robot_params))
    diagram.connect(f"{tau_block.name}.y", "robot.tau")
    diagram.log("robot.qa", "robot.qm", "robot.qmd")
    return diagram.simulate(t_end=t_end, solver="LSODA", rtol=1e-8, atol=1e-10, output_interval=0.005)


@pytest.mark.parametrize("motor_form", ["seed", "consistent"])
def test_rests_in_equilibrium_under_the_holding_torque(motor_form):
    result = _run(Constant("tau", value=list(holding(QA0))), 0.2, motor_form=motor_form)
    np.testing.assert_allclose(result["robot.qa"], np.tile(QA0, (len(result.time), 1)), atol=1e-9)


def test_coulomb_motor_sticks_below_break_away():
    # 0.1 N.m extra on motor 1 is 0.2 N.m on the link side, below a1 = 0.29196 N.m
    tau = holding(QA0) + [0.1, 0.0, 0.0]
    result = _run(Constant("tau", value=list(tau)), 0.2, friction="coulomb")
    qm = result["robot.qm"]
    np.testing.assert_array_equal(qm, np.tile(qm[0], (len(result.time), 1)))
    assert np.all(result["robot.qmd"] == 0.0)


def test_coulomb_motor_breaks_away_and_sticks_again():
    # 0.2 N.m extra on motor 1 (0.4 N.m link side > a1) for 0.1 s, then back to holding
    base = holding(QA0)
    step = Step("tau", step_time=0.1, initial=list(base + [0.2, 0.0, 0.0]), final=list(base))
    result = _run(step, 1.0, friction="coulomb")
    t, qm1, qmd1 = result.time, result["robot.qm[1]"], result["robot.qmd[1]"]
    assert qm1[np.searchsorted(t, 0.1)] - qm1[0] > 0.01           # it moved
    assert np.all(qmd1[t < 0.1] >= 0.0)                           # forwards only
    late = t > 0.8
    assert np.all(qmd1[late] == 0.0)                              # and stuck again
    assert np.ptp(qm1[late]) == 0.0
    # motors 2 and 3 never moved: their holding torque is balanced exactly
    assert np.all(result["robot.qmd[2]"] == 0.0) and np.all(result["robot.qmd[3]"] == 0.0)


def test_coulomb_start_without_holding_torque_slips_at_once():
    # gravity on joint 2 (link side |G2| ~ 1.6 N.m) far exceeds a2: the stuck start must be left
    result = _run(Constant("tau", value=[0.0, 0.0, 0.0]), 0.05, friction="coulomb")
    assert np.abs(result["robot.qmd[2]"]).max() > 0.1
