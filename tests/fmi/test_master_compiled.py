"""The master's native part in compiled code (cosim.fmi.driven): an FMU that interpolates
its inputs (tests/fmi/test_master_interpolation.py's Ramp, x' = u) in a loop with native
states (an integrator and a first-order lag); the same run with the intervals left to
scipy gives the same rows to rounding and the same solver work."""
import shutil

import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.fmi import master
from cosim.fmi.block import FMU
from cosim_blocks.continuous import Integrator
from cosim_blocks.math import Gain
from tests.fmi.test_master_interpolation import ramp_fmu  # noqa: F401 (the fixture)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def run(path, coupling, **options):
    """ramp.u = -int(ramp.x), x(0) = 1: x = cos t, the FMU's output driving the native state
    inside each step."""
    d = Diagram("driven")
    d.add(FMU("ramp", path=path, step=0.05, start={"x0": 1.0}))
    d.add(Integrator("int"))
    d.add(Gain("neg", k=-1.0))
    d.connect("ramp.x", "int.u")
    d.connect("int.y", "neg.u")
    d.connect("neg.y", "ramp.u")
    return d.simulate(t_end=2.0, coupling=coupling, solver="RK45", rtol=1e-8, atol=1e-10,
                      output_interval=0.01, **options)


@pytest.mark.parametrize("coupling", [{"scheme": "explicit", "order": "gauss-seidel", "extrapolation": "linear"},
                                      {"scheme": "implicit", "iteration": "newton"}], ids=["explicit", "implicit"])
def test_compiled_intervals_give_scipys_rows(ramp_fmu, coupling, monkeypatch):  # noqa: F811
    compiled = run(ramp_fmu, coupling)
    counts = compiled.info["native_intervals"]
    assert counts["compiled"] > 0.9 * (counts["compiled"] + counts["scipy"])
    monkeypatch.setattr(master.Driven, "usable", staticmethod(lambda run: False))
    python = run(ramp_fmu, coupling)
    assert "native_intervals" not in python.info
    np.testing.assert_array_equal(compiled.time, python.time)
    for name in ("ramp.x", "int.y"):
        np.testing.assert_allclose(compiled[name], python[name], rtol=0, atol=1e-13)
    for key in ("rhs_evaluations", "coupling_iterations", "macro_steps"):
        assert compiled.info[key] == python.info[key]
    np.testing.assert_allclose(compiled["ramp.x"], np.cos(compiled.time), atol=2e-3)
