"""The robot blocks' output and derivative kernels keep their scratch on the stack
(cosim.pointers.stack_floats): a call allocates nothing on numba's heap, as counted by its
runtime, and gives what it gave with np.empty scratch."""
import numpy as np
import pytest
from numba import carray, njit
from numba.core.runtime import _nrt_python, rtsys

from cosim.pointers import stack_floats
from cosim_blocks.robot import controller, refgen
from cosim_blocks.robot import dynamics as dy
from cosim_blocks.robot.parameters import default_vector

SIZE = 4                         # a module constant: stack_floats takes it as its size


@njit
def _scratch_sum(a):
    s = carray(stack_floats(SIZE), SIZE)
    m = carray(stack_floats(6), (2, 3))
    for i in range(SIZE):
        s[i] = 2.0 * a[i]
    for i in range(6):
        m[i // 3, i % 3] = s[i % SIZE] + i
    return s.sum() + m.sum()


def _allocations(call):
    """Heap allocations of numba's runtime in call() (the stats switched on for the count)."""
    was = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        call()
        return rtsys.get_allocation_stats().alloc - before
    finally:
        if not was:
            _nrt_python.memsys_disable_stats()


def test_stack_scratch_holds_its_values():
    a = np.arange(SIZE, dtype=float)
    expected = 2 * a.sum() + sum(2 * a[i % SIZE] + i for i in range(6))
    assert _scratch_sum(a) == pytest.approx(expected)


def test_a_size_that_is_not_constant_is_refused():
    @njit
    def runtime_size(n):
        return carray(stack_floats(n), 3)[0]
    with pytest.raises(Exception, match="constant size"):
        runtime_size(3)


@njit
def _kernels(n, x_plant, tau, p, x_ref, qa_ref, p_ref, x_c, u_c, p_c, none, dx, dw, tau_c, dxc):
    for _ in range(n):
        dy.plant_derivatives(x_plant, tau, p, 0, 0, none, dx)
        refgen._refgen_derivative(0.0, x_ref, none, qa_ref, p_ref, dw)
        controller._controller_output(0.0, x_c, none, u_c, p_c, tau_c)
        controller._controller_derivative(0.0, x_c, none, u_c, p_c, dxc)


def test_robot_kernels_allocate_nothing():
    """Fifty calls of each kernel allocate what none do (the arguments' unboxing)."""
    import os
    import cosim
    d = cosim.load(os.path.join(os.path.dirname(__file__), "..", "..", "diagrams",
                                "joint_step_ff.toml"))
    d.simulate(t_end=0.01)
    ref, ctrl = d.blocks["refgen"], d.blocks["controller"]
    args = (np.linspace(0.1, 1.2, 12), np.array([0.3, -0.2, 0.1]), default_vector(),
            np.linspace(0.0, 0.8, 9), np.array([0.5, 0.2, 0.4]), ref.kernel().params,
            np.linspace(-0.1, 0.1, ctrl.n_states), np.linspace(0.0, 0.5, 9),
            np.asarray(ctrl.kernel().params, dtype=float), np.zeros(0), np.zeros(12),
            np.zeros(9), np.zeros(3), np.zeros(ctrl.n_states))
    _kernels(1, *args)
    assert _allocations(lambda: _kernels(50, *args)) == _allocations(lambda: _kernels(0, *args))
