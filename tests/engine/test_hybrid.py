"""A hybrid diagram: a continuous plant, a ZOH and a discrete PID at 10 ms, samplers at 25 ms.

Between the 10 ms hits the plant input is held, so the exact solution is the plant's
zero-order-hold discretization: x[k+1] = Phi x[k] + Gamma u[k].
"""
import numpy as np
import pytest

import cosim
from cosim_blocks.continuous import Integrator, StateSpace
from cosim_blocks.discrete import DiscretePID, ZeroOrderHold
from cosim_blocks.logic import Compare, DataTypeConversion
from cosim_blocks.math import Sum
from cosim_blocks.sources import Constant, Sine

A_POLE, B_GAIN, REF = 2.0, 3.0, 1.0       # plant x' = -a x + b u (1/s, 1/s), reference
PERIOD, KP, KI, KD, N = 0.01, 1.5, 4.0, 0.05, 50.0
T_END, GRID = 0.5, 0.005


def hybrid():
    d = cosim.Diagram("hybrid")
    d.add(Constant("ref", value=REF))
    d.add(StateSpace("plant", A=[[-A_POLE]], B=[[B_GAIN]], C=[[1.0]], D=[[0.0]]))
    d.add(ZeroOrderHold("sample", period=PERIOD))
    d.add(Sum("err", signs="+-"))
    d.add(DiscretePID("ctrl", kp=KP, ki=KI, kd=KD, N=N, period=PERIOD))
    d.add(ZeroOrderHold("monitor", period=0.025))
    d.add(ZeroOrderHold("late", period=0.025, offset=0.005))
    for src, dst in [("ref.y", "err.u1"), ("sample.y", "err.u2"), ("err.y", "ctrl.e"),
                     ("ctrl.y", "plant.u"), ("plant.y", "sample.u"), ("plant.y", "monitor.u"),
                     ("plant.y", "late.u")]:
        d.connect(src, dst)
    d.log("plant.y", "ctrl.y", "monitor.y", "late.y")
    return d


def exact(t):
    """Plant state and controller output at times t from the exact discretization."""
    phi = np.exp(-A_POLE * PERIOD)
    gamma = B_GAIN / A_POLE * (1.0 - phi)
    n = int(round(T_END / PERIOD)) + 1
    xs, us, integral, x, e_prev, deriv = [], [], 0.0, 0.0, 0.0, 0.0
    for k in range(n):
        e = REF - x
        # DiscretePID: filtered backward difference, none at the first sample
        deriv = 0.0 if k == 0 else (deriv / N + e - e_prev) / (1.0 / N + PERIOD)
        u = KP * e + KI * integral + KD * deriv
        xs.append(x)
        us.append(u)
        integral += PERIOD * e
        e_prev = e
        x = phi * x + gamma * u
    xs, us = np.array(xs), np.array(us)
    k = np.floor(t / PERIOD + 1e-9).astype(int)
    tau = t - k * PERIOD
    decay = np.exp(-A_POLE * tau)
    return decay * xs[k] + B_GAIN / A_POLE * (1.0 - decay) * us[k], us[k]


@pytest.mark.parametrize("fast", [False, True], ids=["generic", "fused"])
def test_hybrid_multirate_equals_the_exact_discretization(fast):
    result = hybrid().simulate(T_END, rtol=1e-10, atol=1e-12, output_interval=GRID, fast=fast)
    t = result.time
    np.testing.assert_allclose(t, np.arange(0.0, T_END + 1e-9, GRID), atol=1e-12)
    x, u = exact(t)
    np.testing.assert_allclose(result["plant.y"], x, atol=1e-9)
    np.testing.assert_allclose(result["ctrl.y"], u, atol=1e-9)
    # the 25 ms samplers hold the plant output of their last hit (zero before the first)
    for name, offset in (("monitor", 0.0), ("late", 0.005)):
        k = np.floor((t - offset) / 0.025 + 1e-9)
        hit = offset + 0.025 * k
        expected = np.where(k >= 0, exact(np.maximum(hit, 0.0))[0], 0.0)
        np.testing.assert_allclose(result[f"{name}.y"], expected, atol=1e-9, err_msg=name)


def test_hybrid_without_grid_stops_at_every_hit():
    result = hybrid().simulate(0.1, rtol=1e-8, atol=1e-10, fast=False)
    for hit in np.concatenate([np.arange(0.0, 0.1, PERIOD), [0.025, 0.05, 0.075, 0.03, 0.055]]):
        assert np.min(np.abs(result.time - hit)) < 1e-12, hit


def test_stateless_sampled_diagram_on_a_grid_holds_between_hits():
    # no continuous states: the run jumps from hit to hit; grid points in between must show
    # the held sample of the last hit and the source at their own time
    from cosim_blocks.sources import Sine
    d = cosim.Diagram("sampled sine")
    d.add(Sine("src", frequency=1.0))
    d.add(ZeroOrderHold("zoh", period=0.1))
    d.connect("src.y", "zoh.u")
    result = d.simulate(0.5, output_interval=0.025, fast=False)
    t = result.time
    np.testing.assert_allclose(result["src.y"], np.sin(2 * np.pi * t), atol=1e-12)
    hit = 0.1 * np.floor(t / 0.1 + 1e-9)
    np.testing.assert_allclose(result["zoh.y"], np.sin(2 * np.pi * hit), atol=1e-12)


@pytest.mark.parametrize("solver", ["RK45", "LSODA", "BDF", "Radau"])
def test_every_crossing_of_a_sine_is_seen_by_every_solver(solver):
    """Time with sin(2 pi 1.3 t) > 0 over 2 s, integrated through Compare: 3 positive halves.
    LSODA once stepped over a whole half-period (both crossings inside one step): with
    crossings, steps are at most t_end / 50, and the state at a crossing comes from an
    integration that ends there."""
    d = cosim.Diagram("crossings")
    d.add(Sine("wave", frequency=1.3))
    d.add(Compare("positive", op=">", threshold=0.0))
    d.add(DataTypeConversion("real", input_dtype="bool", dtype="float64"))
    d.add(Integrator("time_up"))
    for src, dst in (("wave.y", "positive.u"), ("positive.y", "real.u"), ("real.y", "time_up.u")):
        d.connect(src, dst)
    r = d.simulate(2.0, solver=solver, rtol=1e-9, atol=1e-12, output_interval=0.01)
    assert r["time_up.y"][-1] == pytest.approx(1.5 / 1.3, abs=1e-7)
