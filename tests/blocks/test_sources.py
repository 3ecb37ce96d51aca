"""Source blocks: Constant, Step, Ramp, Sine, FromTable (linear, hold and cubic)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cosim_blocks.sources import Constant, FromTable, Ramp, Sine, Step
from cosim.errors import ParameterError
from cosim.testing import run_block

T = np.linspace(0.0, 2.0, 41)


def test_constant_vector():
    run = run_block(Constant("c", value=[1.5, -2.0]), T)
    assert run["y"].shape == (T.size, 2)
    assert np.all(run["y"] == [1.5, -2.0])


def test_step_switches_at_step_time():
    run = run_block(Step("s", step_time=0.5, initial=[1.0, 2.0], final=[3.0, -1.0]), T)
    before, after = T < 0.5, T >= 0.5
    assert np.all(run["y"][before] == [1.0, 2.0])
    assert np.all(run["y"][after] == [3.0, -1.0])


def test_step_is_a_time_event():
    assert Step("s", step_time=0.5).next_time_event(0.1) == 0.5
    assert Step("s", step_time=0.5).next_time_event(0.5) == np.inf


def test_ramp():
    run = run_block(Ramp("r", slope=2.0, start_time=0.5, initial=1.0), T)
    np.testing.assert_allclose(run["y"], 1.0 + 2.0 * np.maximum(T - 0.5, 0.0))


def test_sine():
    run = run_block(Sine("s", amplitude=2.0, frequency=1.5, phase=0.3, bias=-1.0), T)
    np.testing.assert_allclose(run["y"], -1.0 + 2.0 * np.sin(2 * np.pi * 1.5 * T + 0.3), atol=1e-12)


def test_from_table_linear_interpolates_and_holds_the_ends():
    block = FromTable("f", time=[0.5, 1.0, 1.5], values=[[0.0, 10.0], [2.0, 20.0], [-2.0, 0.0]])
    run = run_block(block, T)
    expected = np.column_stack([np.interp(T, [0.5, 1.0, 1.5], [0.0, 2.0, -2.0]),
                                np.interp(T, [0.5, 1.0, 1.5], [10.0, 20.0, 0.0])])
    np.testing.assert_allclose(run["y"], expected, atol=1e-12)
    assert np.all(run["y"][T <= 0.5] == [0.0, 10.0])
    assert np.all(run["y"][T >= 1.5] == [-2.0, 0.0])


def test_from_table_hold_keeps_the_last_sample():
    block = FromTable("f", time=[0.0, 1.0, 1.5], values=[1.0, 2.0, 3.0], interpolation="hold")
    run = run_block(block, T)
    expected = np.where(T < 1.0, 1.0, np.where(T < 1.5, 2.0, 3.0))
    np.testing.assert_array_equal(run["y"], expected)
    assert block.next_time_event(0.2) == 1.0        # integration stops at the table times
    assert block.next_time_event(1.0) == 1.5
    assert block.next_time_event(1.5) == np.inf


def test_from_table_cubic_is_scipys_spline_and_holds_the_ends():
    from scipy.interpolate import CubicSpline
    times, values = [0.2, 0.6, 1.0, 1.7], [[0.0, 1.0], [1.0, -1.0], [0.5, 2.0], [2.0, 0.0]]
    run = run_block(FromTable("f", time=times, values=values, interpolation="cubic"), T)
    spline = CubicSpline(times, values)
    inside = (T >= 0.2) & (T <= 1.7)
    np.testing.assert_allclose(run["y"][inside], spline(T[inside]), atol=1e-12)
    assert np.all(run["y"][T < 0.2] == values[0])
    assert np.all(run["y"][T > 1.7] == values[-1])


def test_from_table_rejects_bad_tables():
    with pytest.raises(ParameterError, match="strictly increasing"):
        FromTable("f", time=[0.0, 1.0, 1.0], values=[0.0, 1.0, 2.0])
    with pytest.raises(ParameterError, match="3 times but 2 rows"):
        FromTable("f", time=[0.0, 1.0, 2.0], values=[0.0, 1.0])
    with pytest.raises(ParameterError, match="interpolation"):
        FromTable("f", interpolation="quadratic")


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.floats(0.01, 10.0), min_size=1, max_size=8),
       values=st.lists(st.floats(-1e6, 1e6), min_size=9, max_size=9),
       hold=st.booleans())
def test_from_table_hits_its_samples(steps, values, hold):
    times = np.concatenate([[0.0], np.cumsum(steps)])
    values = np.array(values[:times.size])
    block = FromTable("f", time=times.tolist(), values=values.tolist(),
                      interpolation="hold" if hold else "linear")
    for t, v in zip(times, values):
        assert block.output(float(t), None, None, ())[0][0] == pytest.approx(v, rel=1e-12, abs=1e-9)
