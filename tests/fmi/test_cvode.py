"""solver = "CVODE" (cosim.cvode, cosim.cvode_loop) on Model Exchange FMUs compiled by the
tests: the bouncing ball of test_import_me_events (state, time and step events,
completedIntegratorStep) beside its exact solution and fmpy's CVode row by row; Dahlquist
and the Robertson problem (test_stiff_choice) beside fmpy; a failing FMU call and Ctrl-C."""
import os
import shutil
import signal
import threading

import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.errors import Interrupted, SimulationError
from cosim.fmi.block import FMU
from cosim_blocks.discrete import ZeroOrderHold
from cosim_blocks.sources import Step
from tests.fmi.cfmu import Var, build
from tests.fmi.test_fmu_compiled import pendulums  # noqa: F401 (a fixture)
from tests.fmi.test_import_me_events import ball_fmu, ball_fmus, ball_reference  # noqa: F401
from tests.fmi.test_stiff_choice import RTOL, T_START, _agree, roberts  # noqa: F401

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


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
    """A step event every 5 steps; its event iteration changes no state, so CVODE goes on
    without starting again at order 1 (which made its steps 1e-5 s and the height 2e-5 m
    off)."""
    r = _ball(ball_fmu, step_event_every=5).simulate(t_end=1.0, rtol=1e-9, atol=1e-12,
                                                     max_step=0.01, solver="CVODE")
    steps, events = r["ball.steps"][-1], r["ball.events"][-1]
    assert 100 <= steps <= 1000 and steps // 5 <= events - 2 <= steps // 5 + 1
    np.testing.assert_allclose(r["ball.h"], ball_reference(r.time)[0], atol=1e-7)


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


# -- Dahlquist (x' = -k x) and the Robertson problem, row by row beside fmpy's CVode --------
DAHLQUIST_C = r"""
#define NX 1
#define NZ 0
enum { X = 0, DX = 1, K = 2 };
static void m_start(M *m) { m->r[K] = 1.0; }
static void m_init(M *m) { m->x[0] = 1.0; }
static void m_eval(M *m) { m->r[X] = m->x[0]; m->r[DX] = -m->r[K] * m->x[0]; }
static void m_der(M *m, double *dx) { m_eval(m); dx[0] = m->r[DX]; }
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""
DAHLQUIST_VARS = [Var("x", "Float64", 0, "output", "continuous"),
                  Var("der(x)", "Float64", 1, "local", "continuous", derivative=0),
                  Var("k", "Float64", 2, "parameter", "fixed", start=1.0)]


@pytest.fixture(scope="module")
def dahlquist(tmp_path_factory):
    out = tmp_path_factory.mktemp("dahlquist")
    return {fmi: build(out, f"Dahlquist{fmi}", fmi, DAHLQUIST_C, DAHLQUIST_VARS, cs=False)
            for fmi in (2, 3)}


@pytest.mark.parametrize("fmi", (2, 3))
def test_dahlquist_matches_fmpy_row_by_row(dahlquist, fmi):
    d = Diagram("dahlquist")
    d.add(FMU("m", path=dahlquist[fmi], interface="me", start={"k": 2.0}))
    r = d.simulate(t_end=10.0, rtol=1e-8, atol=1e-10, output_interval=0.1, solver="CVODE")
    assert r.info["fmu_calls"] == {"m": "compiled"} and r.info["solver"] == "CVODE"
    ref = fmpy.simulate_fmu(dahlquist[fmi], fmi_type="ModelExchange", stop_time=10.0,
                            output_interval=0.1, relative_tolerance=1e-8,
                            start_values={"k": 2.0}, record_events=False)
    assert len(ref) == len(r.time) == 101
    np.testing.assert_allclose(r.time, ref["time"], atol=1e-12)
    np.testing.assert_allclose(r["m.x"], ref["x"], atol=1e-7)
    np.testing.assert_allclose(r["m.x"], np.exp(-2.0 * r.time), atol=1e-7)


@pytest.mark.parametrize("fmi", (2, 3))
def test_auto_takes_cvode_for_a_stiff_fmu_with_a_step_hook(dahlquist, fmi):
    """k = 1e4 over 10 s is stiff from the start; completedIntegratorStep is a step hook, which
    CVODE calls from compiled code (scipy's LSODA would return to Python each step); on the
    fmpy path (no compiled hook) auto keeps LSODA."""
    for compiled, solver in ((True, "CVODE"), (False, "LSODA")):
        d = Diagram("stiff dahlquist")
        d.add(FMU("m", path=dahlquist[fmi], interface="me", start={"k": 1e4}, compiled=compiled))
        r = d.simulate(t_end=10.0, rtol=1e-6, atol=1e-10, output_interval=1e-3)
        assert r.info["solver"] == solver and "solver_retries" not in r.info
        assert r.info["fastest_mode"] == pytest.approx(1e4)
        np.testing.assert_allclose(r["m.x"], np.exp(-1e4 * r.time), atol=1e-8)


def test_roberts_over_its_default_experiment_matches_fmpy(roberts):
    """1e-5 to 1e8 s, the event at about 2e7 s included (where LSODA fails)."""
    d = Diagram("roberts")
    d.add(FMU("r", path=roberts, interface="me"))
    d.log("r.y1", "r.y2", "r.y3")
    r = d.simulate(t_start=T_START, t_end=1e8, rtol=RTOL, atol=1e-10, output_interval=2e5,
                   solver="CVODE")
    ref = fmpy.simulate_fmu(roberts, fmi_type="ModelExchange", start_time=T_START,
                            stop_time=1e8, output_interval=2e5, relative_tolerance=1e-6,
                            record_events=False)
    assert r.info["solver"] == "CVODE" and "solver_retries" not in r.info
    _agree(r, ref)


# -- hostile: a failing FMU call, Ctrl-C ---------------------------------------------------
def test_a_call_failing_inside_cvode_quotes_the_fmus_message(pendulums):
    d = Diagram("swing")
    d.add(FMU("p", path=pendulums[(2, False)], interface="me", start={"limit": 1.2}))
    d.add(Step("push", step_time=0.0, initial=0.0, final=3.0))
    d.connect("push.y", "p.u")
    with pytest.raises(SimulationError) as failed:
        d.simulate(t_end=5.0, output_interval=0.01, solver="CVODE")
    message = str(failed.value)
    assert "block 'p'" in message and \
        "getDerivatives failed with status error: angle above its limit" in message
    rows = failed.value.partial
    assert rows.time.size > 10 and np.all(np.isfinite(rows["p.y"]))
    assert np.all(np.diff(rows.time) > 0)


def test_ctrl_c_keeps_the_rows_computed(dahlquist):
    """SIGINT a second into a long run: Interrupted, with every row up to there."""
    d = Diagram("long")
    d.add(FMU("m", path=dahlquist[2], interface="me", start={"k": 1e-9}))
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(Interrupted) as stopped:
            d.simulate(t_end=1e6, rtol=1e-10, atol=1e-14, max_step=1e-3, output_interval=1.0,
                       solver="CVODE")
    finally:
        timer.cancel()
    rows = stopped.value.partial
    assert rows.time.size > 100
    np.testing.assert_allclose(rows.time, np.arange(rows.time.size), atol=1e-9)
    np.testing.assert_allclose(rows["m.x"], np.exp(-1e-9 * rows.time), rtol=1e-8)
