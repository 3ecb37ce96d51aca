"""The fused plan's exact Jacobian: each block's partials, their chaining through the wiring,
the banded and sparse forms the stiff solvers get, and the solver's choice of them."""
import numpy as np
from numba import njit

import cosim
from cosim import simulate
from cosim.block import Block, Kernel
from cosim_blocks.continuous import Integrator, StateSpace
from cosim_blocks.math import Gain

from .test_fused import every_kernel_block


def numeric_jacobian(plan, t, x, h=1e-7):
    """Central differences of the generic right-hand side."""
    n = plan.n_states
    J = np.empty((n, n))
    for j in range(n):
        step = h * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += step
        xm[j] -= step
        J[:, j] = (plan.rhs(t, xp) - plan.rhs(t, xm)) / (2 * step)
    return J


def block_partials_numeric(block, t, x, d, u, h=1e-7):
    """Central differences of a block's kernels: rows [outputs, derivatives], cols [x, u]."""
    k = block._kernel
    ny = sum(p.size for p in block.outputs)

    def f(v):
        y, dx = np.empty(ny), np.empty(block.n_states)
        if ny:
            k.output(t, v[:x.size], d, v[x.size:], k.params, y)
        if block.n_states:
            k.derivative(t, v[:x.size], d, v[x.size:], k.params, dx)
        return np.concatenate([y, dx])
    v = np.concatenate([x, u])
    A = np.empty((ny + block.n_states, v.size))
    for j in range(v.size):
        step = h * max(1.0, abs(v[j]))
        vp, vm = v.copy(), v.copy()
        vp[j] += step
        vm[j] -= step
        A[:, j] = (f(vp) - f(vm)) / (2 * step)
    return A


def test_every_block_jacobian_kernel_matches_its_kernels():
    rng = np.random.default_rng(3)
    plan = every_kernel_block().compile(fast=True)
    checked = 0
    for e in plan.entries:
        b = e.block
        k = b._kernel
        if k is None or k.jacobian is None:
            continue
        nu = sum(p.size for p in b.inputs)
        x = b.x0 + 0.1 * rng.standard_normal(b.n_states)
        if isinstance(b, Integrator):
            x = np.minimum(x, 0.7)          # inside its limit: a corner has no derivative
        u = 0.3 * rng.standard_normal(nu) + 0.05
        A = np.zeros((sum(p.size for p in b.outputs) + b.n_states, b.n_states + nu))
        k.jacobian(0.5, x, b.d0.copy(), u, k.params, A)
        np.testing.assert_allclose(A, block_partials_numeric(b, 0.5, x, b.d0.copy(), u),
                                   rtol=1e-6, atol=1e-7, err_msg=b.name)
        checked += 1
    assert checked >= 10


def test_chained_jacobian_equals_differences_of_the_whole_diagram():
    diagram = every_kernel_block()
    fused, generic = diagram.compile(fast=True), every_kernel_block().compile(fast=False)
    rng = np.random.default_rng(1)
    x = fused.x0 + 0.05 * rng.standard_normal(fused.n_states)
    x[fused.entries[[e.name for e in fused.entries].index("limited")].xs] = 0.3
    for t in (0.2, 1.7):
        J = fused.jacobian(t, x)
        numeric = numeric_jacobian(generic, t, x)
        np.testing.assert_allclose(J, numeric, rtol=1e-6, atol=1e-6 * np.abs(numeric).max())


@njit(cache=True)
def _cube_out(t, x, d, u, p, y):
    y[0] = u[0] ** 3 + np.sin(x[0])


@njit(cache=True)
def _cube_der(t, x, d, u, p, dx):
    dx[0] = -x[0] * u[0]


class NoJacobian(Block):
    """A kernel block without a jacobian kernel: the plan differentiates its kernels."""

    def setup(self):
        self.add_input("u")
        self.add_output("y")
        self.add_states(1, [0.5])

    def kernel(self):
        return Kernel(output=_cube_out, derivative=_cube_der)


def loops(count, order=1):
    """`count` independent loops: an `order`-state lag line x' = A x + B e, e = y - g(y),
    through a NoJacobian block and a Gain."""
    d = cosim.Diagram(f"{count} loops")
    A = -np.eye(order) + np.diag(np.ones(order - 1), -1)
    B = np.eye(order, 1)
    C = np.eye(1, order, order - 1)
    for i in range(count):
        d.add(NoJacobian(f"n{i}"))
        d.add(StateSpace(f"x{i}", A=A.tolist(), B=B.tolist(), C=C.tolist(), D=[[0.0]],
                         x0=(1.0 + 0.01 * i) * np.ones(order)))
        d.add(Gain(f"g{i}", k=-0.5))
        for src, dst in [(f"x{i}.y", f"n{i}.u"), (f"n{i}.y", f"g{i}.u"), (f"g{i}.y", f"x{i}.u")]:
            d.connect(src, dst)
        d.log(f"x{i}.y")
    return d


def test_a_block_without_jacobian_kernel_is_differenced_and_chained():
    fused, generic = loops(1, 2).compile(fast=True), loops(1, 2).compile(fast=False)
    x = np.array([0.3, -0.7, 0.2])
    np.testing.assert_allclose(fused.jacobian(0.0, x), numeric_jacobian(generic, 0.0, x),
                               rtol=1e-6, atol=1e-8)


def test_independent_parts_give_a_band_and_the_solvers_use_it(monkeypatch):
    monkeypatch.setattr(simulate, "SPARSE_MIN", 10)     # the structure from 10 states on
    count, order = 6, 1                     # 6 x (1 + 1) states, bandwidth 1 + 1
    diagram = loops(count, order)
    plan = diagram.compile(fast=True)
    ml, mu = plan.fused.band
    assert (ml, mu) == (order, order)
    rng = np.random.default_rng(0)
    x = rng.standard_normal(plan.n_states)
    J = plan.jacobian(0.1, x)
    f = plan.fused
    _, jac_banded = f.solver_functions(1.0, banded=True)
    band = jac_banded(0.1, x)
    assert band.shape == (ml + mu + 1, plan.n_states)
    for i in range(plan.n_states):
        for j in range(max(0, i - ml), min(plan.n_states, i + mu + 1)):
            assert band[i - j + mu, j] == J[i, j]
    rows, cols = f.pattern
    assert np.count_nonzero(J) <= rows.size and np.all(J[rows, cols] == J[rows, cols])
    outside = np.ones_like(J, dtype=bool)
    outside[rows, cols] = False
    assert not np.any(J[outside])
    reference = loops(count, order).simulate(2.0, fast=False, solver="Radau", rtol=1e-10,
                                             atol=1e-12, output_interval=0.5)
    for solver, structure in (("LSODA", "banded"), ("BDF", "sparse"), ("Radau", "sparse")):
        result = diagram.simulate(2.0, solver=solver, rtol=1e-8, atol=1e-10, output_interval=0.5)
        assert result.info["jacobian"] == f"exact, {structure}"
        np.testing.assert_allclose(result.data, reference.data, rtol=1e-5, atol=1e-7)


def test_small_diagrams_keep_the_dense_jacobian():
    result = loops(2).simulate(1.0, solver="LSODA", output_interval=0.5)
    assert result.info["jacobian"] == "exact, dense"
