"""Laws the engine must keep for any input (hypothesis): exact integrals of piecewise constant
signals, sample hits at offset + k period for any period and offset."""
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

import cosim
from cosim_blocks.continuous import Integrator
from cosim_blocks.discrete import ZeroOrderHold
from cosim_blocks.sources import FromTable, Ramp

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(steps=st.lists(st.floats(0.01, 1.0), min_size=1, max_size=6),
       values=st.lists(st.floats(-100.0, 100.0), min_size=7, max_size=7),
       tail=st.floats(0.0, 0.5))
def test_a_held_table_integrates_exactly(steps, values, tail):
    times = np.concatenate([[0.0], np.cumsum(steps)])
    values = np.array(values[:times.size])
    t_end = float(times[-1] + tail) or 0.1
    d = cosim.Diagram()
    d.add(FromTable("u", time=times.tolist(), values=values.tolist(), interpolation="hold"))
    d.add(Integrator("i"))
    d.connect("u.y", "i.u")
    result = d.simulate(t_end, fast=False)
    widths = np.diff(np.minimum(np.append(times, np.inf), t_end))
    exact = float(np.sum(values * np.maximum(widths, 0.0)))
    assert result["i.y"][-1] == pytest.approx(exact, rel=1e-9, abs=1e-9)


@SETTINGS
@given(period=st.floats(0.003, 0.2), offset_fraction=st.floats(0.0, 0.99))
def test_sample_hits_for_any_period_and_offset(period, offset_fraction):
    offset = offset_fraction * period
    d = cosim.Diagram()
    d.add(Ramp("clock", slope=1.0))
    d.add(ZeroOrderHold("zoh", period=period, offset=offset))
    d.connect("clock.y", "zoh.u")
    result = d.simulate(0.5, fast=False)
    t = result.time
    hits = offset + period * np.arange(int(np.floor((0.5 - offset) / period + 1e-12)) + 1)
    for hit in hits:                        # every hit is a major time of the run
        assert np.min(np.abs(t - hit)) <= 1e-12 * max(1.0, hit)
    # after each row, the held value is the time of the last hit at or before it
    k = np.floor((t - offset + 1e-12 * np.maximum(1.0, t)) / period)
    expected = np.where(k >= 0, offset + period * k, 0.0)
    np.testing.assert_allclose(result["zoh.y"], expected, rtol=0, atol=1e-12)


COEFFICIENT = st.one_of(st.just(0.0), st.floats(0.05, 5.0), st.floats(-5.0, -0.05))


@settings(max_examples=15, deadline=None)
@given(zeta=st.floats(0.1, 2.0), omega=st.floats(0.5, 10.0), b1=COEFFICIENT, b0=COEFFICIENT)
def test_any_stable_second_order_transfer_function_follows_control(zeta, omega, b1, b0):
    import control
    from cosim_blocks.continuous import TransferFunction
    from cosim_blocks.sources import Step
    assume(b1 != 0.0 or b0 != 0.0)
    num, den = [b1, b0], [1.0, 2.0 * zeta * omega, omega ** 2]
    d = cosim.Diagram()
    d.add(Step("u"))
    d.add(TransferFunction("tf", num=num, den=den))
    d.connect("u.y", "tf.u")
    result = d.simulate(3.0, rtol=1e-9, atol=1e-12, output_interval=0.05, fast=False)
    reference = control.step_response(control.tf(num, den), result.time).outputs
    scale = max(1.0, float(np.max(np.abs(reference))))
    np.testing.assert_allclose(result["tf.y"], reference, atol=1e-6 * scale)
