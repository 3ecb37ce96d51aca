"""solver = "CVODE" (cosim.cvode, cosim.cvode_loop) on Model Exchange FMUs with events:
the bouncing ball of test_import_me_events (state, time and step events,
completedIntegratorStep), beside its exact solution and fmpy's CVode row by row."""
import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim_blocks.discrete import ZeroOrderHold

from .test_import_me_events import ball_fmu, ball_fmus, ball_reference  # noqa: F401 (fixtures)


def _ball(path, **start):
    d = Diagram("ball")
    d.add(FMU("ball", path=path, start=start))
    return d


def test_state_and_time_events_match_the_exact_solution(ball_fmu):
    r = _ball(ball_fmu, h0=1.5).simulate(t_end=2.5, rtol=1e-9, atol=1e-12, max_step=0.01,
                                         solver="CVODE")
    assert r.info["solver"] == "CVODE"
    height, events = ball_reference(r.time, h0=1.5)
    np.testing.assert_allclose(r["ball.h"], height, atol=1e-7)
    n_bounces = sum(1 for te in events if te < 2.5) - 1      # one event is the kick
    assert r["ball.bounces"][-1] == n_bounces >= 3
    assert r["ball.events"][-1] == n_bounces + 1            # no spurious event iteration
    for te in events[events < 2.5]:       # every event is a recorded point (BDF's accuracy)
        assert np.min(np.abs(r.time - te)) < 1e-8
    assert r["ball.steps"][-1] >= 0.95 * r.info["steps"]   # completedIntegratorStep after the
    # steps (not those ending at a crossing: the event iteration follows them)


def test_events_on_an_output_grid(ball_fmu):
    r = _ball(ball_fmu).simulate(t_end=2.0, rtol=1e-9, atol=1e-12, output_interval=0.01,
                                 solver="CVODE")
    np.testing.assert_allclose(r.time, np.linspace(0.0, 2.0, 201), atol=1e-12)
    np.testing.assert_allclose(r["ball.h"], ball_reference(r.time)[0], atol=1e-7)


def test_step_events_run_the_event_iteration(ball_fmu):
    """CVODE starts again at order 1 after each event, as fmpy's does: every 25 steps here
    (within 1e-5 of the exact height, as fmpy at this rtol)."""
    r = _ball(ball_fmu, step_event_every=25).simulate(t_end=1.0, rtol=1e-7, atol=1e-10,
                                                      max_step=0.01, solver="CVODE")
    steps, events = r["ball.steps"][-1], r["ball.events"][-1]
    assert steps >= 200 and steps // 25 <= events - 2 <= steps // 25 + 1
    np.testing.assert_allclose(r["ball.h"], ball_reference(r.time)[0], atol=1e-5)


def test_a_time_event_at_a_sample_hit(ball_fmu):
    d = _ball(ball_fmu)
    d.add(ZeroOrderHold("zoh", period=0.05, unit="m"))
    d.connect("ball.h", "zoh.u")
    r = d.simulate(t_end=1.5, rtol=1e-10, atol=1e-12, solver="CVODE")
    height, events = ball_reference(r.time)
    np.testing.assert_allclose(r["ball.h"], height, atol=1e-7)
    assert r["ball.events"][-1] == np.sum(events < 1.5)
    hits = np.round(r.time / 0.05) * 0.05
    on_hits = np.abs(r.time - hits) < 1e-12
    np.testing.assert_allclose(r["zoh.y"][on_hits], ball_reference(hits[on_hits])[0], atol=1e-7)
    assert np.sum(on_hits) >= 30


def test_the_rows_match_fmpys_cvode(ball_fmu):
    """Row by row beside fmpy.simulate_fmu with CVode on the same grid; the kick's row at
    t = 0.55 s holds the state after it, as fmpy's does."""
    r = _ball(ball_fmu).simulate(t_end=1.0, rtol=1e-10, atol=1e-12, output_interval=0.05,
                                 solver="CVODE")
    ref = fmpy.simulate_fmu(ball_fmu, stop_time=1.0, output_interval=0.05,
                            relative_tolerance=1e-10, record_events=False)
    assert len(ref) == len(r.time)
    np.testing.assert_allclose(r.time, ref["time"], atol=1e-12)
    for name in ("h", "v"):
        np.testing.assert_allclose(r[f"ball.{name}"], ref[name], atol=1e-6)
    np.testing.assert_array_equal(r["ball.bounces"], ref["bounces"])
