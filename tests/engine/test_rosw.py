"""cosim.rosw's ROS34PW2 step over a fused program: order 3 in fixed steps, a stiff case
against scipy's Radau, the Jacobian kept across steps, and a step rejected with a kept
(wrong) Jacobian tried again with a new one."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim import program as pg
from cosim import rk45, rodas, rosw
from cosim.diagram import Diagram
from cosim.plan import Plan
from cosim_blocks.continuous import TransferFunction
from cosim_blocks.sources import Sine


def _plan(fast_tau):
    """Sine -> lag 1/(fast_tau s + 1) -> oscillator 1/(s^2 + 0.4 s + 4): three states."""
    d = Diagram("lags")
    d.add(Sine("src", amplitude=1.0, frequency=1.0))
    d.add(TransferFunction("fast", num=[1.0], den=[fast_tau, 1.0]))
    d.add(TransferFunction("osc", num=[4.0], den=[1.0, 0.4, 4.0]))
    d.connect("src.y", "fast.u")
    d.connect("fast.y", "osc.u")
    plan = Plan(d)
    return plan, plan.initial_state()


class Stepper:
    """rosw.step over a plan's fused program, counting right-hand sides and Jacobians."""

    def __init__(self, plan):
        self.f, self.n = plan.fused, plan.n_states
        self.R, self.piv = rosw.work(self.n)
        self.scratch = self.f._scratch()
        self.calls = self.jacobians = 0

    def rhs(self, t, y):
        out = np.zeros(self.n)
        pg.rhs_into(t, np.ascontiguousarray(y), self.f.prog, self.f.B, out)
        return out

    def step(self, t, y, h, t_bound, rtol=1e3, atol=1e3):
        rodas.rhs(t, y, np.inf, self.f.prog, self.f.B, self.R[2 * self.n + rodas.F0])
        ok, t_new, h_next, c, j = rosw.step(t, y, h, t_bound, rtol, atol, np.inf, self.f.prog,
                                            self.f.B, self.scratch, self.R, self.piv,
                                            rk45.no_drive(self.f.B))
        assert ok
        self.calls, self.jacobians = self.calls + c + 1, self.jacobians + j
        y[:] = self.R[2 * self.n + rodas.Y_NEW]
        return t_new, h_next


def test_fixed_steps_converge_at_order_three():
    plan, x0 = _plan(0.1)
    s = Stepper(plan)
    ref = solve_ivp(s.rhs, (0.0, 1.0), x0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for steps in (10, 20, 40):
        s, y, t = Stepper(plan), x0.copy(), 0.0
        for k in range(steps):
            t, _ = s.step(k / steps, y, 1.0 / steps, (k + 1) / steps)
        assert t == 1.0
        errors.append(np.max(np.abs(y - ref)))
        assert s.jacobians == -(-steps // rosw.MAX_AGE)            # kept while h stays
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(orders > 2.7), (errors, orders)


def test_a_stiff_case_matches_radau():
    plan, x0 = _plan(1e-5)                          # a mode of -1e5 1/s
    s = Stepper(plan)
    ref = solve_ivp(s.rhs, (0.0, 2.0), x0, method="Radau", rtol=1e-10, atol=1e-12).y[:, -1]
    y, t, h, steps = x0.copy(), 0.0, 1e-3, 0
    while t < 2.0:
        t, h = s.step(t, y, h, 2.0, rtol=1e-6, atol=1e-9)
        steps += 1
    np.testing.assert_allclose(y, ref, rtol=1e-5, atol=1e-8)
    assert steps < 2000 and s.jacobians < steps


def test_a_step_rejected_with_a_kept_jacobian_is_tried_again_with_a_new_one():
    """A kept Jacobian of zeros (as if from a slow model) on the -1e5 1/s mode, driven by the
    sine: the step of 0.01 s fails, the same step with the new Jacobian is accepted
    (L-stable: the fast lag follows the sine)."""
    plan, y = _plan(1e-5)
    s = Stepper(plan)
    numbers = s.R.reshape(-1)
    numbers[rosw.KEPT], numbers[rosw.AGE], numbers[rosw.H_LU] = 1.0, 0.0, 0.0   # J = 0 kept
    t, _ = s.step(0.0, y, 0.01, 0.01, rtol=1e-3, atol=1e-6)
    assert t == 0.01 and s.jacobians == 1
    assert s.calls == 1 + 3 + 3                    # f at y, three stages, three again


def test_the_sparse_solve_is_the_dense_one_bit_for_bit():
    """rosw._factor and _solve (over the factors' non-zeros) against cosim.rodas's
    _lu_factor and _lu_solve on a sparse matrix that needs pivoting."""
    rng = np.random.default_rng(3)
    n = 12
    a = np.where(rng.random((n, n)) < 0.25, rng.normal(size=(n, n)) * 1e3, 0.0)
    a += np.diag(rng.random(n))                       # small diagonals: rows get swapped
    R, piv = rosw.work(n)
    R[n:2 * n] = a
    dense, dense_piv = a.copy(), np.zeros(n, dtype=np.int64)
    assert rosw._factor(R[n:2 * n], piv) and rodas._lu_factor(dense, dense_piv)
    assert np.any(piv[:n] != np.arange(n))
    np.testing.assert_array_equal(R[n:2 * n], dense)
    b = rng.normal(size=n)
    R[2 * n] = b
    rosw._solve(R, 2 * n, piv)
    rodas._lu_solve(dense, dense_piv, b)
    np.testing.assert_array_equal(R[2 * n], b)
