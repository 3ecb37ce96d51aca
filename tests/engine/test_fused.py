"""The fused numba plan gives the same result as the generic path (fast=False)."""
import os

import numpy as np
import pytest

import cosim
from cosim_blocks.continuous import PID, Derivative, Integrator, StateSpace, TransferFunction
from cosim_blocks.math import Demux, Gain, Mux, Product, Saturation, Sum
from cosim_blocks.sources import FromTable, Ramp, Sine, Step

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "..", "diagrams", "examples", "msd_pid.toml")


def every_kernel_block():
    d = cosim.Diagram("kernels")
    d.add(Sine("sine", amplitude=[1.0, 0.5], frequency=[0.7, 1.3]))
    d.add(Ramp("ramp", slope=0.2))
    d.add(FromTable("table", time=[0.0, 1.0, 2.0], values=[0.0, 1.0, -0.5]))
    d.add(Step("step", step_time=0.4, final=2.0))
    d.add(Mux("mux", sizes=[2, 1, 1]))
    d.add(Gain("mix", k=[[1.0, 0.5, 0.0, 0.2], [0.0, -1.0, 1.0, 0.0], [0.3, 0.0, 0.0, 1.0]]))
    d.add(Demux("split", sizes=[1, 1, 1]))
    d.add(Saturation("sat", lower=-0.6, upper=0.6))
    d.add(Product("prod", ops="**"))
    d.add(Sum("err", signs="+-"))
    d.add(PID("pid", kp=2.0, ki=1.0, kd=0.1, N=30.0, lower=-3.0, upper=3.0))
    d.add(TransferFunction("plant", num=[1.0], den=[1.0, 0.6, 1.0]))
    d.add(Integrator("limited", upper=0.8))
    d.add(Derivative("rate", a=0.05))
    d.add(StateSpace("ss", A=[[-1.0, 0.0], [1.0, -2.0]], B=[[1.0], [0.0]], C=[[0.0, 1.0]],
                     D=[[0.5]]))
    for src, dst in [("sine.y", "mux.u1"), ("ramp.y", "mux.u2"), ("table.y", "mux.u3"),
                     ("mux.y", "mix.u"), ("mix.y", "split.u"), ("split.y1", "sat.u"),
                     ("sat.y", "prod.u1"), ("split.y2", "prod.u2"), ("step.y", "err.u1"),
                     ("plant.y", "err.u2"), ("err.y", "pid.e"), ("pid.y", "plant.u"),
                     ("split.y3", "limited.u"), ("prod.y", "rate.u"), ("sine.y[2]", "ss.u")]:
        d.connect(src, dst)
    d.log("sat.y", "prod.y", "plant.y", "pid.y", "limited.y", "rate.y", "ss.y", "mix.y[2]")
    return d


@pytest.mark.parametrize("make", [every_kernel_block, lambda: cosim.load(EXAMPLE)],
                         ids=["every kernel block", "msd example"])
def test_fused_equals_generic(make):
    options = dict(rtol=1e-8, atol=1e-10, output_interval=0.02)
    diagram = make()
    assert diagram.compile(fast=True).fused is not None
    assert diagram.compile(fast=False).fused is None
    fused = diagram.simulate(3.0, fast=True, **options)
    generic = make().simulate(3.0, fast=False, **options)
    assert fused.columns == generic.columns
    np.testing.assert_allclose(fused.time, generic.time)
    np.testing.assert_allclose(fused.data, generic.data, rtol=1e-9, atol=1e-11)


def test_fused_jacobian_of_a_linear_diagram_is_its_matrix():
    # the msd example in closed loop is linear where the PID does not saturate
    diagram = cosim.load(EXAMPLE)
    fused, generic = diagram.compile(fast=True), cosim.load(EXAMPLE).compile(fast=False)
    assert fused.n_states == 4             # PID integral and filter, plant position and speed
    x = np.array([1e-3, -2e-3, 1e-4, 5e-4])
    J = fused.jacobian(1.0, x)
    n = generic.n_states
    numeric = np.empty((n, n))
    for j in range(n):
        h = 1e-6
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        numeric[:, j] = (generic.rhs(1.0, xp) - generic.rhs(1.0, xm)) / (2 * h)
    np.testing.assert_allclose(J, numeric, rtol=1e-5, atol=1e-4 * np.abs(numeric).max())
    # and the plan's signals are left as at (t, x)
    np.testing.assert_allclose(fused.rhs(1.0, x), generic.rhs(1.0, x), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("solver", ["Radau", "BDF"])
def test_implicit_solvers_with_the_fused_jacobian_agree_with_generic(solver):
    options = dict(solver=solver, rtol=1e-8, atol=1e-11, output_interval=0.05)
    fused = cosim.load(EXAMPLE).simulate(3.0, fast=True, **options)
    generic = cosim.load(EXAMPLE).simulate(3.0, fast=False, **options)
    np.testing.assert_allclose(fused.data, generic.data, rtol=1e-5, atol=1e-8)


def test_a_thousand_block_chain_is_fused_like_any_diagram():
    """No size limit: a plan compiles nothing (the kernels are shared), so 1000 Gains in a
    loop through an integrator fuse and give the generic path's x' = -x."""
    d = cosim.Diagram("chain")
    d.add(Integrator("x", x0=1.0))
    prev = "x.y"
    for i in range(1000):
        d.add(Gain(f"g{i}", k=-1.0 if i == 0 else 1.0))
        d.connect(prev, f"g{i}.u")
        prev = f"g{i}.y"
    d.connect(prev, "x.u")
    d.log("x.y")
    plan = d.compile()
    assert plan.fused is not None
    np.testing.assert_allclose(plan.jacobian(0.0, plan.x0), [[-1.0]])
    options = dict(solver="RK45", rtol=1e-6, atol=1e-9, output_interval=0.5)
    fused = d.simulate(2.0, plan=plan, **options)
    generic = d.simulate(2.0, fast=False, **options)
    np.testing.assert_allclose(fused["x.y"], generic["x.y"], rtol=1e-12)
    np.testing.assert_allclose(fused["x.y"], np.exp(-fused.time), rtol=1e-5)




def test_the_program_refuses_arrays_that_are_not_contiguous():
    from cosim import program
    plan = every_kernel_block().compile(fast=True)
    f = plan.fused
    strided = np.zeros(2 * plan.n_states)[::2]
    with pytest.raises(ValueError, match="C-contiguous"):
        program.rhs_into(0.0, strided, f.prog, f.B, np.empty(plan.n_states))
    np.testing.assert_array_equal(f.rhs(0.0, strided), f.rhs(0.0, np.zeros(plan.n_states)))


def test_the_right_hand_side_leaves_out_outputs_no_derivative_reads():
    """lag's output feeds only a gain: the right-hand side evaluates the step (its input)
    and lag's derivative, not lag's output; the outputs pass evaluates it."""
    def make():
        d = cosim.Diagram("tail")
        d.add(Step("step", step_time=0.0, final=2.0))
        d.add(TransferFunction("lag", num=[1.0], den=[0.5, 1.0]))
        d.add(Gain("view", k=3.0))
        d.connect("step.y", "lag.u")
        d.connect("lag.y", "view.u")
        return d
    plan, generic = make().compile(fast=True), make().compile(fast=False)
    lag = next(e for e in plan.entries if e.name == "lag").out_slices[0]
    x = np.array([0.7])
    plan.S[lag] = -1.0
    np.testing.assert_array_equal(plan.rhs(0.1, x), generic.rhs(0.1, x))
    assert plan.S[lag][0] == -1.0
    plan.continuous_outputs(0.1, x)
    generic.continuous_outputs(0.1, x)
    np.testing.assert_array_equal(plan.S, generic.S)
