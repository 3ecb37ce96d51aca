"""Friction identified from simulated constant-speed runs of the FlexibleRobot block."""
import numpy as np
import pytest

from cosim_blocks.robot.parameters import load_parameters
from cosim_blocks.robot.identify import friction, friction_runs

P = load_parameters()
N = 0.5                      # gear ratio of every axis


PROGRESS = []               # (runs done, runs in all) reported by the runs of the fixture


@pytest.fixture(scope="module")
def coulomb_runs():
    speeds = {1: [1.0, 2.5, 4.0, 6.0], 2: [0.5, 1.0, 1.8], 3: [1.0, 3.0, 6.0]}
    return friction_runs.simulated_runs(speeds, friction="coulomb",
                                        progress=lambda done, total: PROGRESS.append((done, total)))


def test_runs_reach_their_speeds(coulomb_runs):
    for axis, (speed, _) in coulomb_runs.items():
        assert speed.min() > 0.4
    np.testing.assert_allclose(coulomb_runs[1][0], [1.0, 2.5, 4.0, 6.0], rtol=2e-2)


def test_fit_of_simulated_runs_returns_the_blocks_friction(coulomb_runs):
    """tau = n F(n w) at constant speed: 4.52 gives back (n a, n^2 b) of 6.1 on every axis."""
    fits = friction.fit_axes(coulomb_runs)
    for axis in (1, 2, 3):
        a, b = P[f"a{axis}"], P[f"b{axis}"]
        fit = fits[axis]["coulomb_viscous"]
        assert fit["a"] == pytest.approx(N * a, rel=1e-3)
        assert fit["b"] == pytest.approx(N**2 * b, rel=1e-2, abs=1e-5)
        assert fit.r_squared > 0.999


def test_viscous_runs_fit_the_viscous_model():
    data = friction_runs.simulated_runs({2: [0.5, 1.2, 1.8]}, friction="viscous")
    fit = friction.fit_axes(data)[2]["viscous"]
    assert fit["c"] == pytest.approx(N**2 * P["c2"], rel=1e-3)


def test_progress_is_reported_per_run_and_drawn_only_on_a_terminal(coulomb_runs):
    import io
    import os
    assert PROGRESS == [(k, 10) for k in range(1, 11)]
    log = io.StringIO()                      # a log or a pipe: no bar
    bar = friction_runs.progress_bar(log)
    bar(1, 3)
    bar.close()
    assert log.getvalue() == ""
    leader, follower = os.openpty()          # a terminal: the bar is drawn
    with os.fdopen(follower, "w") as terminal:
        bar = friction_runs.progress_bar(terminal)
        bar(2, 3)
        bar.close()
    text = os.read(leader, 4096).decode()
    os.close(leader)
    assert "friction runs" in text and "2/3" in text
