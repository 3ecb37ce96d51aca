"""Step control on several Co-Simulation FMUs in one loop (the two-mass oscillator, two FMUs
the test builds with the exporter), recorded on an output grid its variable macro steps do
not land on: against the exact solution row by row, never worse than the fixed step it
starts from. (Before, the grid points inside a macro step of a diagram without native
states were never recorded while running and were all filled with the final values.)"""
import shutil

import numpy as np
import pytest

from tests.fmi import two_mass

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
H = 1e-2          # s: the communication step, and the step control's first step
GRID = 5e-3       # s: the output grid


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return two_mass.build(tmp_path_factory.mktemp("two_mass_sc"))


def error(fmus, coupling, **tol):
    r = two_mass.diagram(fmus, H).simulate(t_end=0.5, coupling=coupling, output_interval=GRID, **tol)
    assert np.allclose(r.time, np.arange(101) * GRID)
    return r, float(np.max(np.abs(r["mass1.x1"] - two_mass.reference(r.time))))


@pytest.mark.parametrize("scheme", [{"scheme": "explicit", "order": "gauss-seidel"},
                                    {"scheme": "implicit", "iteration": "newton"}])
def test_step_control_is_never_worse_than_the_fixed_step_it_starts_from(fmus, scheme):
    tol = {"rtol": 1e-4, "atol": 1e-7}
    fixed, fixed_err = error(fmus, scheme | {"extrapolation": "quadratic"}, **tol)
    controlled, controlled_err = error(fmus, scheme | {"extrapolation": "quadratic", "step_control": True},
                                       **tol)
    assert controlled.info["macro_steps"] != fixed.info["macro_steps"]       # it resized
    assert controlled_err <= fixed_err
    assert controlled_err < 1e-2 * two_mass.P["x10"]
