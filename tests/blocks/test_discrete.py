"""Sampled blocks: ZeroOrderHold, UnitDelay, DiscretePID (output from (d, u), then update)."""
import numpy as np
import pytest

from cosim_blocks.discrete import DiscretePID, UnitDelay, ZeroOrderHold
from cosim.block import Discrete
from cosim.errors import ParameterError
from cosim.testing import check_declarations, run_block

T = np.round(np.arange(0.0, 1.0 + 1e-9, 0.01), 12)


def last_hit(t, period, offset=0.0):
    """Index of the last sample hit at or before t (-1 before the first)."""
    return np.floor((t - offset) / period + 1e-9).astype(int)


def test_zero_order_hold_samples_and_holds_with_an_offset():
    zoh = ZeroOrderHold("z", period=0.1, offset=0.05, n=2)
    assert zoh.sample_time == Discrete(0.1, 0.05)
    run = run_block(zoh, T, lambda t: [np.sin(3 * t), t])
    k = last_hit(T, 0.1, 0.05)
    hit = 0.05 + 0.1 * k
    expected = np.where((k >= 0)[:, None], np.column_stack([np.sin(3 * hit), hit]), 0.0)
    np.testing.assert_allclose(run["y"], expected, atol=1e-12)


def test_unit_delay_gives_the_previous_sample():
    run = run_block(UnitDelay("z", period=0.1, x0=[7.0, 8.0]), T, lambda t: [t, -t])
    k = last_hit(T, 0.1)
    prev = 0.1 * (k - 1)
    expected = np.where((k >= 1)[:, None], np.column_stack([prev, -prev]), [7.0, 8.0])
    np.testing.assert_allclose(run["y"], expected, atol=1e-12)


def _discrete_pid_reference(e, T, kp, ki, kd, N, lo=-np.inf, hi=np.inf):
    """The recurrence of DiscretePID's docstring, sample by sample."""
    tf = 1.0 / N
    integral, prev, deriv, ys = 0.0, 0.0, 0.0, []
    for k, ek in enumerate(e):
        deriv = 0.0 if k == 0 else (tf * deriv + ek - prev) / (tf + T)
        raw = kp * ek + ki * integral + kd * deriv
        ys.append(min(max(raw, lo), hi))
        if not ((raw > hi and ek > 0) or (raw < lo and ek < 0)):
            integral += T * ek
        prev = ek
    return np.array(ys)


def test_discrete_pid_follows_its_recurrence():
    period, kp, ki, kd, N = 0.1, 2.0, 3.0, 0.4, 20.0

    def e(t):
        return np.sin(4 * t) + 0.5

    run = run_block(DiscretePID("pid", kp=kp, ki=ki, kd=kd, N=N, period=period), T, e)
    hits = np.arange(11) * period
    ys = _discrete_pid_reference(e(hits), period, kp, ki, kd, N)
    np.testing.assert_allclose(run["y"], ys[last_hit(T, period)], rtol=1e-12, atol=1e-12)


def test_discrete_pid_limits_and_holds_its_integral():
    period = 0.1
    pid = DiscretePID("pid", kp=1.0, ki=5.0, period=period, lower=-1.0, upper=1.5)
    run = run_block(pid, T, lambda t: 1.0 if t < 0.6 else -0.5)
    hits = np.arange(11) * period
    ys = _discrete_pid_reference(np.where(hits < 0.6, 1.0, -0.5), period, 1.0, 5.0, 0.0, 100.0,
                                 -1.0, 1.5)
    np.testing.assert_allclose(run["y"], ys[last_hit(T, period)], atol=1e-12)
    assert ys.max() == 1.5
    # raw output 1 + 5 I: 1, 1.5, then 2 > 1.5 (saturated, e > 0): I is held at 0.2 until e < 0
    assert run.discrete[(T >= 0.2) & (T < 0.6), 0] == pytest.approx(0.2)


def test_discrete_pid_rejects_crossed_limits():
    with pytest.raises(ParameterError, match="lower > upper"):
        DiscretePID("pid", lower=1.0, upper=0.0)


@pytest.mark.parametrize("block", [ZeroOrderHold("z"), UnitDelay("u", x0=[1.0, 2.0]),
                                   DiscretePID("pid", kp=1.0, ki=1.0, kd=1.0, n=2)],
                         ids=lambda b: b.name)
def test_declarations_agree(block):
    report = check_declarations(block)
    assert report.ok and not report.warnings, str(report)
