"""Kernels as C entry points (cosim.kernels) and `cosim precompile`: a kernel called through
its entry point computes what the kernel computes; compiled once, a later process only loads."""
import ctypes
import os
import subprocess
import sys

import numpy as np
import pytest

from cosim import kernels
from cosim_blocks.continuous import StateSpace
from cosim_blocks.math import Gain

_P = ctypes.POINTER(ctypes.c_double)
_N = ctypes.c_ssize_t
VECTOR = ctypes.CFUNCTYPE(None, ctypes.c_double, *([_P, _N] * 5))
MATRIX = ctypes.CFUNCTYPE(None, ctypes.c_double, *([_P, _N] * 5), _N)


def _ptr(a):
    return a.ctypes.data_as(_P), a.size


def test_a_vector_entry_point_computes_the_kernels_outputs():
    block = Gain("g", k=[[1.0, 2.0], [-3.0, 0.5]])
    k = block._kernel
    u, y = np.array([0.7, -1.1]), np.zeros(2)
    x = d = np.zeros(0)
    VECTOR(kernels.address(k.output))(0.0, *_ptr(x), *_ptr(d), *_ptr(u), *_ptr(k.params), *_ptr(y))
    np.testing.assert_allclose(y, np.concatenate(block.output(0.0, x, d, [u])), rtol=1e-15)


def test_a_matrix_entry_point_computes_the_kernels_partials():
    A = [[0.0, 1.0], [-2.0, -0.5]]
    block = StateSpace("ss", A=A, B=[[0.0], [1.0]], C=[[1.0, 0.0]], D=[[0.25]])
    k = block._kernel
    x, d, u = np.array([0.3, -0.1]), np.zeros(0), np.array([0.5])
    out = np.zeros((3, 3))                 # rows [y, dx], columns [x, u]
    MATRIX(kernels.address(k.jacobian, matrix=True))(
        0.0, *_ptr(x), *_ptr(d), *_ptr(u), *_ptr(k.params), out.ctypes.data_as(_P), 3, 3)
    np.testing.assert_allclose(out, [[1.0, 0.0, 0.25], [0.0, 1.0, 0.0], [-2.0, -0.5, 1.0]])


def test_a_function_that_is_not_a_numba_kernel_is_refused():
    with pytest.raises(TypeError, match="not a numba function"):
        kernels.address(lambda t, x, d, u, p, y: None)


COUNT_COMPILES = """
import sys
import cosim             # first: it points numba at the cache before numba is imported
from numba.core import event
compiled = []
class Count(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Count())
diagram = cosim.load(sys.argv[1])
diagram.simulate(0.5)
diagram.simulate(0.5)    # the plan reused: its parameters read again
print(len(compiled), "pint" in sys.modules)
"""


def test_precompile_then_a_first_run_compiles_nothing(tmp_path):
    """`cosim precompile` in an empty cache; then a new process runs a shipped diagram of
    the robot twice (the second reuses the plan) without one numba compile, and without
    pint (its units are remembered)."""
    env = dict(os.environ, COSIM_CACHE=str(tmp_path / "cache"))
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-m", "cosim", "precompile"], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "kernels of" in done.stdout
    diagram = os.path.join(os.path.dirname(__file__), "..", "..", "diagrams", "trajectory_ab.toml")
    script = tmp_path / "count.py"
    script.write_text(COUNT_COMPILES)
    run = subprocess.run([sys.executable, str(script), diagram], env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split()[-2:] == ["0", "False"], run.stdout


def test_precompile_refuses_no_workers():
    done = subprocess.run([sys.executable, "-m", "cosim", "precompile", "--workers", "0"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip() == "error: precompile: --workers must be at least 1, got 0"


def _local_kernel_block():
    """A block whose kernel is a numba function defined inside a function."""
    from numba import njit

    import cosim

    @njit
    def out(t, x, d, u, p, y):
        y[0] = u[0]

    class Local(cosim.Block):
        def setup(self):
            self.add_input("u")
            self.add_output("y")

        def output(self, t, x, d, u):
            return [u[0]]

        def kernel(self):
            return cosim.Kernel(output=out)
    return Local


def test_a_kernel_that_is_not_module_level_is_named_with_its_block():
    import cosim
    from cosim.errors import DiagramError
    from cosim_blocks.continuous import Integrator
    d = cosim.Diagram("local")
    d.add(_local_kernel_block()("copy"))
    d.add(Integrator("x", x0=1.0))
    d.connect("x.y", "copy.u")
    d.connect("copy.y", "x.u")
    with pytest.raises(DiagramError, match="block 'copy': kernel .* is not a module-level "
                                           "function .*fast = false"):
        d.compile()
    assert d.compile(fast=False).fused is None
