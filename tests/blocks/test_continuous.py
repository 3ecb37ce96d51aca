"""Continuous blocks: Integrator (limits), StateSpace, TransferFunction, Derivative, PID."""
import control
import numpy as np
import pytest

import cosim
from cosim_blocks.continuous import PID, Derivative, Integrator, StateSpace, TransferFunction
from cosim_blocks.math import Sum
from cosim_blocks.sources import Step
from cosim.errors import ParameterError
from cosim.testing import check_declarations, run_block

T = np.linspace(0.0, 3.0, 61)


def test_integrator_integrates_from_x0():
    run = run_block(Integrator("i", x0=[1.0, -1.0]), T, lambda t: [2.0, np.cos(t)])
    np.testing.assert_allclose(run["y"], np.column_stack([1.0 + 2.0 * T, -1.0 + np.sin(T)]),
                               rtol=1e-8, atol=1e-9)


def test_integrator_holds_at_its_limits():
    # u = +1 until t = 1 s, then -1: x rises to the upper limit 0.5 (t = 0.5 s), stays there,
    # leaves it at t = 1 s and stops at the lower limit -0.25 (t = 1.75 s)
    run = run_block(Integrator("i", lower=-0.25, upper=0.5), T, lambda t: 1.0 if t < 1.0 else -1.0,
                    breaks=[1.0])
    expected = np.where(T < 0.5, T, np.where(T < 1.0, 0.5, np.maximum(0.5 - (T - 1.0), -0.25)))
    np.testing.assert_allclose(run["y"], expected, atol=1e-7)
    assert run.events and run.events[0] == pytest.approx(0.5, abs=1e-6)


@pytest.mark.parametrize("fast", [False, True], ids=["generic", "fused"])
def test_integrator_limits_in_a_diagram(fast):
    d = cosim.Diagram()
    d.add(Step("u", step_time=1.0, initial=1.0, final=-1.0))
    d.add(Integrator("i", lower=-0.25, upper=0.5))
    d.connect("u.y", "i.u")
    d.log("i.y")
    r = d.simulate(3.0, output_interval=0.05, rtol=1e-9, atol=1e-12, fast=fast)
    t = r.time
    expected = np.where(t < 0.5, t, np.where(t < 1.0, 0.5, np.maximum(0.5 - (t - 1.0), -0.25)))
    np.testing.assert_allclose(r["i.y"], expected, atol=1e-7)


def test_integrator_starting_at_its_limit():
    run = run_block(Integrator("i", x0=1.0, upper=1.0), T, lambda t: 1.0 if t < 1.0 else -1.0,
                    breaks=[1.0])
    np.testing.assert_allclose(run["y"], np.where(T < 1.0, 1.0, 2.0 - T), atol=1e-7)


def test_integrator_rejects_x0_outside_its_limits():
    with pytest.raises(ParameterError, match="lower <= x0 <= upper"):
        Integrator("i", x0=2.0, upper=1.0)


def test_state_space_against_control():
    A = [[0.0, 1.0], [-4.0, -0.8]]
    B = [[0.0], [2.0]]
    C = [[1.0, 0.0], [0.0, 1.0]]
    D = [[0.0], [0.5]]
    block = StateSpace("ss", A=A, B=B, C=C, D=D, x0=[0.2, 0.0])
    assert block.outputs[0].feedthrough == ("u",)
    run = run_block(block, T, np.sin)
    ref = control.forced_response(control.ss(A, B, C, D), T, np.sin(T), X0=[0.2, 0.0])
    np.testing.assert_allclose(run["y"], ref.outputs.T, atol=2e-4)
    np.testing.assert_allclose(run.states, ref.states.T, atol=2e-4)


def test_state_space_without_d_has_no_feedthrough():
    block = StateSpace("ss", A=[[-1.0]], B=[[1.0]], C=[[2.0]], D=[[0.0]])
    assert block.outputs[0].feedthrough == ()
    assert check_declarations(block).ok
    with pytest.raises(ParameterError, match="'A' must be square"):
        StateSpace("ss", A=[[1.0, 2.0]], B=[[1.0]], C=[[1.0]])


@pytest.mark.parametrize("num, den", [([4.0], [1.0, 0.8, 4.0]), ([1.0, 2.0], [1.0, 3.0, 2.5]),
                                      ([2.0, 1.0], [1.0, 4.0])])
def test_transfer_function_step_response_equals_control(num, den):
    block = TransferFunction("tf", num=num, den=den)
    run = run_block(block, T, lambda t: 1.0)
    ref = control.step_response(control.tf(num, den), T)
    np.testing.assert_allclose(run["y"], ref.outputs, atol=1e-6)


def test_transfer_function_from_a_control_object():
    sys = control.tf([3.0], [1.0, 2.0, 3.0])
    block = TransferFunction.from_control("tf", sys)
    run = run_block(block, T, lambda t: 1.0)
    np.testing.assert_allclose(run["y"], control.step_response(sys, T).outputs, atol=1e-6)


def test_transfer_function_must_be_proper():
    with pytest.raises(ParameterError, match="proper"):
        TransferFunction("tf", num=[1.0, 0.0, 0.0], den=[1.0, 1.0])


def test_derivative_filter_of_a_ramp():
    # s / (a s + 1) applied to u = t gives 1 - exp(-t / a)
    a = 0.2
    run = run_block(Derivative("d", a=a), T, lambda t: t)
    np.testing.assert_allclose(run["y"], 1.0 - np.exp(-T / a), atol=1e-8)


def test_derivative_filter_gain_at_a_frequency():
    a, w = 0.05, 10.0
    t = np.linspace(0.0, 2.0, 401)
    run = run_block(Derivative("d", a=a), t, lambda s: np.sin(w * s))
    steady = run["y"][t > 1.0]
    assert np.max(np.abs(steady)) == pytest.approx(w / np.hypot(1.0, a * w), rel=1e-3)


def test_pid_open_loop_step_response():
    # e = 1: y = kp + ki t + kd N exp(-N t)
    kp, ki, kd, N = 2.0, 3.0, 0.5, 20.0
    run = run_block(PID("pid", kp=kp, ki=ki, kd=kd, N=N), T, lambda t: 1.0)
    np.testing.assert_allclose(run["y"], kp + ki * T + kd * N * np.exp(-N * T), rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(run.states[:, 0], T, atol=1e-9)        # the integral of e


def _integral_at_3s(anti_windup):
    """The integral state at t = 3 s for kp = ki = 1, e = 1, upper = 3, kb = 4 (saturated from 2 s)."""
    if anti_windup == "none":
        return 3.0
    if anti_windup == "clamping":
        return 2.0
    # back-calculation: I' = e + kb (3 - (1 + I)) = 9 - 4 I from I(2) = 2
    return 2.25 - 0.25 * np.exp(-4.0)


@pytest.mark.parametrize("anti_windup", ["clamping", "none", "backcalc"])
def test_pid_output_limit_and_anti_windup(anti_windup):
    # kp = ki = 1, e = 1, upper = 3: the raw output 1 + t reaches the limit at t = 2 s
    t = np.linspace(0.0, 3.0, 31)
    pid = PID("pid", kp=1.0, ki=1.0, upper=3.0, anti_windup=anti_windup, kb=4.0)
    run = run_block(pid, t, lambda s: 1.0)
    np.testing.assert_allclose(run["y"], np.minimum(1.0 + t, 3.0), atol=1e-7)
    assert run.states[-1, 0] == pytest.approx(_integral_at_3s(anti_windup), abs=1e-6)


def test_pi_controller_with_an_integrator_plant_analytic():
    # x' = u, u = 3 e + 2 int(e), e = 1 - x: X/R = (3s + 2)/((s + 1)(s + 2)), x = 1 + e^-t - 2 e^-2t
    d = cosim.Diagram("pi loop")
    d.add(Step("r"))
    d.add(Sum("e", signs="+-"))
    d.add(PID("pid", kp=3.0, ki=2.0))
    d.add(Integrator("plant"))
    d.connect("r.y", "e.u1")
    d.connect("plant.y", "e.u2")
    d.connect("e.y", "pid.e")
    d.connect("pid.y", "plant.u")
    d.log("plant.y")
    r = d.simulate(4.0, output_interval=0.1, rtol=1e-10, atol=1e-12, fast=False)
    t = r.time
    np.testing.assert_allclose(r["plant.y"], 1.0 + np.exp(-t) - 2.0 * np.exp(-2.0 * t), atol=1e-8)


@pytest.mark.parametrize("block", [
    Integrator("i"), Integrator("il", upper=1.0), StateSpace("ss", D=[[1.0]]),
    TransferFunction("tf", num=[1.0, 2.0], den=[1.0, 3.0]), Derivative("d"),
    PID("pid", kp=1.0, ki=1.0, kd=1.0)], ids=lambda b: b.name)
def test_declarations_agree(block):
    report = check_declarations(block)
    assert report.ok and not report.warnings, str(report)


def test_per_element_parameters_repeat_one_value_or_need_one_per_element():
    pid = PID("pid", kp=[1.0, 2.0], ki=0.5, n=2)
    run = run_block(pid, T[:3], lambda t: [1.0, 1.0])
    np.testing.assert_allclose(run["y"][0], [1.0, 2.0])
    with pytest.raises(ParameterError, match=r"parameter 'upper': needs 1 or 2 values"):
        PID("pid", upper=[1.0, 2.0, 3.0], n=2)
    with pytest.raises(ParameterError, match=r"parameter 'x0': needs 1 or 3 values"):
        Derivative("d", n=3, x0=[0.0, 1.0])
    with pytest.raises(ParameterError, match=r"parameter 'lower'"):
        Integrator("i", x0=[0.0, 0.0], lower=[[-1.0, -1.0]])
