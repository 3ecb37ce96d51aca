"""Algebraic blocks: Gain, Sum, Product, Saturation (with its events), Mux, Demux, Function."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import cosim
from cosim_blocks.continuous import Integrator
from cosim_blocks.math import Demux, Function, Gain, Mux, Product, Saturation, Sum
from cosim_blocks.sources import Sine
from cosim.errors import CosimError, ParameterError
from cosim.testing import check_declarations, run_block

from . import functions

finite = st.floats(-1e3, 1e3, allow_nan=False)


def out(block, *u, t=0.0):
    y = block.output(t, block.x0, block.d0, tuple(np.atleast_1d(np.asarray(v, float)) for v in u))
    return [np.asarray(v) for v in y]


def test_gain_scalar_vector_matrix():
    assert out(Gain("g", k=2.5, n=3), [1.0, -2.0, 4.0])[0].tolist() == [2.5, -5.0, 10.0]
    assert out(Gain("g", k=[1.0, 2.0, 3.0]), [1.0, 1.0, -1.0])[0].tolist() == [1.0, 2.0, -3.0]
    k = np.array([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0]])
    g = Gain("g", k=k.tolist())
    assert (g.inputs[0].size, g.outputs[0].size) == (3, 2)
    u = np.array([0.5, 1.5, -2.0])
    np.testing.assert_allclose(out(g, u)[0], k @ u)


def test_gain_ports_carry_the_units():
    g = Gain("g", k=2.0, input_unit="rad", output_unit="N.m")
    assert (g.inputs[0].unit, g.outputs[0].unit) == ("rad", "N.m")


@settings(max_examples=50, deadline=None)
@given(k=st.lists(st.lists(finite, min_size=3, max_size=3), min_size=2, max_size=2),
       u=st.lists(finite, min_size=3, max_size=3), v=st.lists(finite, min_size=3, max_size=3),
       a=finite, b=finite)
def test_gain_is_linear(k, u, v, a, b):
    g = Gain("g", k=k)
    u, v = np.array(u), np.array(v)
    lhs = out(g, a * u + b * v)[0]
    rhs = a * out(g, u)[0] + b * out(g, v)[0]
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-6)


@settings(max_examples=50, deadline=None)
@given(u=st.lists(st.lists(finite, min_size=2, max_size=2), min_size=3, max_size=3),
       v=st.lists(st.lists(finite, min_size=2, max_size=2), min_size=3, max_size=3),
       a=finite, b=finite)
def test_sum_is_linear_with_its_signs(u, v, a, b):
    s = Sum("s", signs="+-+", n=2)
    u, v = np.array(u), np.array(v)
    np.testing.assert_allclose(out(s, *u)[0], u[0] - u[1] + u[2], rtol=1e-12, atol=1e-9)
    lhs = out(s, *(a * u + b * v))[0]
    np.testing.assert_allclose(lhs, a * out(s, *u)[0] + b * out(s, *v)[0], rtol=1e-9, atol=1e-6)


def test_sum_rejects_bad_signs():
    with pytest.raises(ParameterError, match="signs"):
        Sum("s", signs="+*")


def test_product_multiplies_and_divides_elementwise():
    p = Product("p", ops="**/", n=2)
    np.testing.assert_allclose(out(p, [2.0, 3.0], [4.0, -1.0], [8.0, 0.5])[0], [1.0, -6.0])
    with pytest.raises(ParameterError, match="ops"):
        Product("p", ops="*+")


def test_saturation_limits_each_element():
    s = Saturation("s", lower=[-1.0, 0.0], upper=[1.0, 2.0], n=2)
    assert out(s, [-3.0, 1.0])[0].tolist() == [-1.0, 1.0]
    assert out(s, [0.5, 5.0])[0].tolist() == [0.5, 2.0]
    assert s.n_zero_crossings == 4
    with pytest.raises(ParameterError, match="lower > upper"):
        Saturation("s", lower=1.0, upper=0.0)


def _saturated_sine_diagram():
    d = cosim.Diagram("saturated sine")
    d.add(Sine("sine", amplitude=1.0, frequency=1.0))
    d.add(Saturation("sat", lower=-0.5, upper=0.5))
    d.add(Integrator("area"))
    d.connect("sine.y", "sat.u")
    d.connect("sat.y", "area.u")
    d.log("sat.y", "area.y")
    return d


@pytest.mark.parametrize("fast", [False, True], ids=["generic", "fused"])
def test_saturation_events_are_located_and_the_integral_is_exact(fast):
    result = _saturated_sine_diagram().simulate(0.5, rtol=1e-9, atol=1e-12, fast=fast)
    # the corners of sat(sin(2 pi t)) at t = 1/12 and 5/12 s are major times of the run
    for corner in (1.0 / 12.0, 5.0 / 12.0):
        assert np.min(np.abs(result.time - corner)) < 1e-9
    ramp = (1.0 - math.cos(math.pi / 6.0)) / (2.0 * math.pi)
    assert result["area.y"][-1] == pytest.approx(2.0 * ramp + 0.5 / 3.0, rel=1e-8)
    np.testing.assert_allclose(result["sat.y"], np.clip(np.sin(2 * np.pi * result.time), -0.5, 0.5),
                               atol=1e-9)


def test_mux_and_demux_round_trip():
    m = Mux("m", sizes=[2, 1, 3])
    y = out(m, [1.0, 2.0], [3.0], [4.0, 5.0, 6.0])[0]
    assert y.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    d = Demux("d", sizes=[1, 3, 2])
    parts = out(d, y)
    assert [p.tolist() for p in parts] == [[1.0], [2.0, 3.0, 4.0], [5.0, 6.0]]
    assert [p.size for p in d.outputs] == [1, 3, 2]


def test_function_from_an_import_path():
    f = Function("f", function="tests.blocks.functions:polar", inputs={"xy": 2},
                 outputs={"r": 1, "phi": 1})
    r, phi = out(f, [0.0, 2.0])
    assert r.tolist() == [2.0]
    assert phi[0] == pytest.approx(math.pi / 2)
    assert check_declarations(f).ok


def test_function_from_a_callable_runs_against_time():
    f = Function("f", function=functions.scaled_time)
    t = np.linspace(0.0, 1.0, 11)
    run = run_block(f, t, lambda s: 3.0)
    np.testing.assert_allclose(run["y"], 3.0 * t)


def test_function_errors_name_the_block():
    with pytest.raises(ParameterError, match=r"block 'f' \(Function\), parameter 'function': cannot import"):
        Function("f", function="tests.blocks.functions:missing")
    with pytest.raises(ParameterError, match="import path"):
        Function("f", function="no_colon_here")
    f = Function("f", function=functions.two_values)
    with pytest.raises(CosimError, match=r"block 'f' \(Function\) at t = 0 s: the callable returned 2 value"):
        out(f, [1.0])


@pytest.mark.parametrize("block", [
    Gain("g", k=[[1.0, 2.0], [3.0, 4.0]]), Sum("s", signs="+-"), Product("p", ops="*/"),
    Saturation("sat"), Mux("m"), Demux("d")], ids=lambda b: b.type_name())
def test_declarations_agree(block):
    report = check_declarations(block)
    assert report.ok and not report.warnings, str(report)


def test_a_diagram_with_a_python_only_block_falls_back_to_the_generic_path():
    d = cosim.Diagram()
    d.add(Sine("s"))
    d.add(Function("f", function=functions.scaled_time))
    d.add(Integrator("i"))
    d.connect("s.y", "f.u")
    d.connect("f.y", "i.u")
    assert d.compile(fast=True).fused is None
    fast = d.simulate(1.0, fast=True, output_interval=0.1)
    generic = d.simulate(1.0, fast=False, output_interval=0.1)
    np.testing.assert_array_equal(fast.data, generic.data)


@pytest.mark.parametrize("fast", [False, True], ids=["generic", "fused"])
def test_division_by_zero_is_a_not_finite_signal_not_a_crash(fast):
    d = cosim.Diagram()
    d.add(Sine("s"))
    d.add(Product("p", ops="/"))
    d.connect("s.y", "p.u1")
    with pytest.raises(cosim.SimulationError, match=r"signal 'p.y' is not finite at t = 0 s \(block 'p'\)"):
        d.simulate(1.0, fast=fast)
