"""The exported Co-Simulation FMUs' integrator (fmus/templates/solver.c, ROS34PW2 with a kept
Jacobian) built alone with gcc and called through ctypes: its order with the exact and with a
wrong Jacobian (a W-method), a stiff case against scipy's Radau, and when it takes a new
Jacobian (after solver_forget, a rejected step, every 20 steps)."""
import ctypes
import shutil
import subprocess

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim import rosw
from cosim.fmi.export import TEMPLATES

RHS = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                       ctypes.POINTER(ctypes.c_double))
JAC = RHS


@pytest.fixture(scope="module")
def solver(tmp_path_factory):
    out = tmp_path_factory.mktemp("solver") / "solver.so"
    subprocess.run([shutil.which("gcc"), "-shared", "-fPIC", "-O2", "-std=c99", "-I", str(TEMPLATES),
                    str(TEMPLATES / "solver.c"), "-o", str(out), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    lib.solver_work_size.restype = ctypes.c_size_t
    lib.solver_work_size.argtypes = [ctypes.c_int]
    lib.solver_iwork_size.restype = ctypes.c_size_t
    lib.solver_iwork_size.argtypes = [ctypes.c_int]
    return lib


class Problem:
    """f(t, x) and its Jacobian (None: differences) as C callbacks that count their calls."""

    def __init__(self, lib, n, f, jac=None):
        self.lib, self.n, self.calls, self.jacobians = lib, n, 0, 0
        self.rhs_at = self.jacobian_at = lambda t, x: None      # a test's probes

        def rhs(_, t, x, dx):
            self.calls += 1
            self.rhs_at(t, np.ctypeslib.as_array(x, (n,)))
            np.ctypeslib.as_array(dx, (n,))[:] = f(t, np.ctypeslib.as_array(x, (n,)))

        def jacobian(_, t, x, J):
            self.jacobians += 1
            self.jacobian_at(t, np.ctypeslib.as_array(x, (n,)))
            np.ctypeslib.as_array(J, (n * n,))[:] = np.ravel(jac(t, np.ctypeslib.as_array(x, (n,))))
        self.rhs, self.jac = RHS(rhs), (JAC(jacobian) if jac else None)
        self.work = np.zeros(lib.solver_work_size(n))
        self.iwork = np.zeros(lib.solver_iwork_size(n), dtype=np.intc)
        self.message = ctypes.create_string_buffer(256)

    def _call(self, name, t, t_end, x, h, rtol, atol):
        tt, hh = ctypes.c_double(t), ctypes.c_double(h)
        status = getattr(self.lib, name)(
            self.rhs, self.jac, None, self.n, ctypes.byref(tt), ctypes.c_double(t_end),
            x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), ctypes.byref(hh),
            ctypes.c_double(rtol), ctypes.c_double(atol),
            self.work.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
            self.iwork.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), self.message, 256)
        assert status == 0, self.message.value
        return tt.value, hh.value

    def step(self, t, h, x, rtol=1e3, atol=1e3):
        """One step of exactly h (s) from (t, x), x in place (loose tolerances: accepted)."""
        return self._call("solver_step", t, t + h, x, h, rtol, atol)

    def integrate(self, t, t_end, x, rtol, atol):
        return self._call("solver_integrate", t, t_end, x, 0.0, rtol, atol)

    def forget(self):
        self.lib.solver_forget(self.work.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), self.n)


def _f(t, x):                             # non-autonomous and nonlinear
    return np.array([x[1], -x[0] + np.cos(t) * (1.0 - x[0] ** 2) * x[1]])


def _exact_jac(t, x):
    return [[0.0, 1.0], [-1.0 - 2.0 * np.cos(t) * x[0] * x[1], np.cos(t) * (1.0 - x[0] ** 2)]]


@pytest.mark.parametrize("jac", [_exact_jac, lambda t, x: np.zeros((2, 2)),
                                 lambda t, x: 3.0 * np.eye(2)], ids=["exact", "zero", "wrong"])
def test_fixed_steps_converge_at_order_three_with_any_jacobian(solver, jac):
    """ROS34PW2 is a W-method: order 3 with the exact Jacobian, none, or a wrong one (and no
    df/dt), so a Jacobian kept from earlier steps keeps the order."""
    ref = solve_ivp(_f, (0.0, 1.0), [1.0, 0.5], method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for steps in (10, 20, 40):
        p, x, t = Problem(solver, 2, _f, jac), np.array([1.0, 0.5]), 0.0
        for k in range(steps):
            p.forget()                    # every step with the given matrix at (t, x)
            t, _ = p.step(k / steps, 1.0 / steps, x)
        errors.append(np.max(np.abs(x - ref)))
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(orders > 2.7), (errors, orders)


def test_a_stiff_case_matches_radau(solver):
    """Van der Pol with mu = 1000 over 2 s (relaxation, stiff) at rtol 1e-6 against Radau at 1e-11."""
    mu = 1000.0
    f = lambda t, x: np.array([x[1], mu * (1.0 - x[0] ** 2) * x[1] - x[0]])
    jac = lambda t, x: [[0.0, 1.0], [-2.0 * mu * x[0] * x[1] - 1.0, mu * (1.0 - x[0] ** 2)]]
    ref = solve_ivp(f, (0.0, 2.0), [2.0, 0.0], method="Radau", rtol=1e-11, atol=1e-11,
                    jac=jac).y[:, -1]
    for with_jac in (jac, None):
        p, x = Problem(solver, 2, f, with_jac), np.array([2.0, 0.0])
        t, _ = p.integrate(0.0, 2.0, x, 1e-6, 1e-6)
        assert t == 2.0
        np.testing.assert_allclose(x, ref, rtol=1e-4, atol=1e-6)


def test_the_jacobian_is_kept_while_the_step_stays_and_forgotten_on_request(solver):
    p, x = Problem(solver, 2, _f, _exact_jac), np.array([1.0, 0.5])
    for k in range(45):
        p.step(0.01 * k, 0.01, x)
    assert p.jacobians == 3                               # steps 0, 20, 40
    assert p.calls == 4 * 45                              # f at x and three stages
    p.forget()
    p.step(0.45, 0.01, x)
    assert p.jacobians == 4
    p.step(0.46, 0.02, x)                                 # a new step size: the same J, a new LU
    assert p.jacobians == 4


def test_a_step_rejected_with_a_kept_jacobian_is_tried_again_with_a_new_one(solver):
    """x0' = -lam (x0 - cos x1), x1' = 1, with lam from 1 to 1e6 /s after 1 s: the first step
    after the change, with the Jacobian kept from before, is rejected; the same step (0.01 s)
    is tried again with a new Jacobian at its start before any shorter one, and the run goes
    on to Radau's solution."""
    stiff = [False]
    lam = lambda: 1e6 if stiff[0] else 1.0
    f = lambda t, x: np.array([-lam() * (x[0] - np.cos(x[1])), 1.0])
    jac = lambda t, x: [[-lam(), -lam() * np.sin(x[1])], [0.0, 0.0]]
    p, x = Problem(solver, 2, f, jac), np.array([1.0, 0.0])
    for k in range(90):
        p.step(0.01 * k, 0.01, x, rtol=1e-3, atol=1e-3)
    stiff[0] = True
    start, before = x.copy(), p.jacobians
    seen = []
    p.jacobian_at = lambda t, x: seen.append((t, x.copy()))
    times = []
    p.rhs_at = lambda t, x: times.append(t)
    t, _ = p.step(0.9, 0.01, x, rtol=1e-3, atol=1e-3)
    assert p.jacobians == before + 1 and seen[0][0] == 0.9
    np.testing.assert_array_equal(seen[0][1], start)
    assert len(times) >= 7 and times[4:7] == times[1:4]        # f at x, 3 stages, 3 again
    ref = solve_ivp(f, (0.9, 1.0), start, method="Radau", rtol=1e-10, atol=1e-12).y[:, -1]
    t, _ = p.integrate(t, 1.0, x, 1e-6, 1e-9)
    np.testing.assert_allclose(x, ref, rtol=1e-5)



def test_steps_with_a_sparse_pivoted_jacobian_are_the_method_written_out(solver):
    """The solves run over the nonzeros of the LU factors only; with row exchanges (the motor
    rows' entries dominate, as in the robot) the steps of a flexible-joint-like linear system
    are ROS34PW2 written out with numpy (cosim.rosw's tableau, dense solves)."""
    rng = np.random.default_rng(5)
    A = np.zeros((9, 9))
    A[0:3, 3:6] = np.eye(3)                                 # q' = v
    A[3:6, 0:3], A[3:6, 3:6] = rng.normal(size=(3, 3)) * 50.0, -np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    A[3:6, 6:9] = np.diag([4e4, 5e4, 6e4])                  # v' also driven by the motors
    A[6:9, 0:3], A[6:9, 6:9] = np.diag([3e5, 2e5, 1e5]), -np.diag([1e3, 2e3, 3e3])
    f = lambda t, x: A @ x + np.sin(t)
    p, x = Problem(solver, 9, f, lambda t, x: A), np.linspace(0.1, 0.9, 9)
    ref, t = x.copy(), 0.0
    for h in (1e-4, 1e-4, 2e-4, 5e-5):
        p.step(t, h, x, rtol=1e6, atol=1e6)
        W, K = np.eye(9) / (rosw.GAMMA * h) - A, []
        for s in range(rosw.STAGES):
            y = ref + sum(rosw.A[s, j] * K[j] for j in range(s))
            K.append(np.linalg.solve(W, f(t + rosw.ALPHA[s] * h, y) + sum(rosw.C[s, j] / h * K[j] for j in range(s))))
        ref, t = ref + sum(m * k for m, k in zip(rosw.M, K)), t + h
        np.testing.assert_allclose(x, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
