"""RK45's compiled interval loop (cosim.rk45_loop) on Model Exchange FMUs compiled by the
tests: the bouncing ball of test_import_me_events (state, time and step events,
completedIntegratorStep) and a Van der Pol oscillator, row by row and event by event beside
scipy's RK45 stepped from Python (the path a progress bar keeps); a plan it cannot take (the
fmpy path: no compiled kernels) falls back to scipy's, and the result's info says which ran."""
import shutil

import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.errors import SimulationError
from cosim.fmi.block import FMU
from cosim_blocks.discrete import ZeroOrderHold
from tests.fmi.cfmu import Var, build
from tests.fmi.test_cvode import DAHLQUIST_C, DAHLQUIST_VARS
from tests.fmi.test_import_me_events import ball_fmu, ball_fmus, ball_reference  # noqa: F401

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
COMPILED = "compiled"
FROM_PYTHON = "scipy's, from Python: "


def _run(d, progress=False, **options):
    return d.simulate(progress=progress, **options)


def _same(a, b, names):
    """The same rows (times and values) to rounding, and the same solver work."""
    assert a.time.size == b.time.size
    np.testing.assert_allclose(a.time, b.time, rtol=1e-10, atol=1e-12)
    for name in names:
        np.testing.assert_allclose(a[name], b[name], rtol=1e-10, atol=1e-12)
    assert a.info["rhs_evaluations"] == b.info["rhs_evaluations"]


def _ball(path, zoh=False, **start):
    d = Diagram("ball")
    d.add(FMU("ball", path=path, start=start))
    if zoh:                                     # a sample hit every 50 ms
        d.add(ZeroOrderHold("zoh", period=0.05, unit="m"))
        d.connect("ball.h", "zoh.u")
    return d


BALL_NAMES = ("ball.h", "ball.v", "ball.bounces", "ball.steps", "ball.events")


@pytest.mark.parametrize("case", [
    dict(options=dict(t_end=2.5, rtol=1e-9, atol=1e-12, max_step=0.01)),
    dict(options=dict(t_end=2.0, rtol=1e-9, atol=1e-12, output_interval=0.01)),
    dict(start=dict(step_event_every=5), options=dict(t_end=1.0, rtol=1e-9, atol=1e-12)),
    dict(zoh=True, options=dict(t_end=1.5, rtol=1e-10, atol=1e-12)),
    dict(zoh=True, options=dict(t_end=1.5, output_interval=0.025))],
    ids=["steps", "grid", "step events", "sample hits", "hits on the grid"])
def test_the_ball_matches_scipys_path_row_by_row(ball_fmu, case):
    d = _ball(ball_fmu, zoh=case.get("zoh", False), **case.get("start", {}))
    fast = _run(d, **case["options"])
    slow = _run(d, progress=True, **case["options"])
    assert fast.info["solver"] == slow.info["solver"] == "RK45"
    assert fast.info["rk45_steps"] == COMPILED
    assert slow.info["rk45_steps"] == FROM_PYTHON + "a progress bar is shown"
    _same(fast, slow, BALL_NAMES + (("zoh.y",) if case.get("zoh") else ()))
    assert fast["ball.events"][-1] >= 2            # a bounce and the kick at least
    height = ball_reference(fast.time, h0=1.0)[0]
    np.testing.assert_allclose(fast["ball.h"], height, atol=1e-5)


VDP_C = r"""
#define NX 2
#define NZ 0
enum { X0 = 0, X1 = 1, DX0 = 2, DX1 = 3, MU = 4 };
static void m_start(M *m) { m->r[MU] = 1.0; }
static void m_init(M *m) { m->x[0] = 2.0; m->x[1] = 0.0; }
static void m_eval(M *m) {
    m->r[X0] = m->x[0]; m->r[X1] = m->x[1];
    m->r[DX0] = m->x[1];
    m->r[DX1] = m->r[MU] * (1.0 - m->x[0] * m->x[0]) * m->x[1] - m->x[0];
}
static void m_der(M *m, double *dx) { m_eval(m); dx[0] = m->r[DX0]; dx[1] = m->r[DX1]; }
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""
VDP_VARS = [Var("x0", "Float64", 0, "output", "continuous"),
            Var("x1", "Float64", 1, "output", "continuous"),
            Var("der(x0)", "Float64", 2, "local", "continuous", derivative=0),
            Var("der(x1)", "Float64", 3, "local", "continuous", derivative=1),
            Var("mu", "Float64", 4, "parameter", "fixed", start=1.0)]


@pytest.fixture(scope="module")
def van_der_pol(tmp_path_factory):
    out = tmp_path_factory.mktemp("vdp")
    return {fmi: build(out, f"VanDerPol{fmi}", fmi, VDP_C, VDP_VARS, cs=False)
            for fmi in (2, 3)}


@pytest.mark.parametrize("fmi", (2, 3))
def test_van_der_pol_with_its_step_hook_matches_scipys_path(van_der_pol, fmi):
    """completedIntegratorStep after every step, called from compiled code; the stiffness
    looks of auto (after 10, 100, 1000 steps) are Python's, between compiled steps."""
    d = Diagram("vdp")
    d.add(FMU("m", path=van_der_pol[fmi], interface="me"))
    for grid in (None, 0.1):
        options = dict(t_end=20.0, rtol=1e-8, atol=1e-10, output_interval=grid)
        fast, slow = _run(d, **options), _run(d, progress=True, **options)
        assert fast.info["rk45_steps"] == COMPILED and fast.info["solver"] == "RK45"
        assert FROM_PYTHON in slow.info["rk45_steps"]
        _same(fast, slow, ("m.x0", "m.x1"))
        assert fast.time.size > 200          # past the stiffness look at 100 steps


def test_a_plan_without_compiled_kernels_falls_back(ball_fmu):
    """The fmpy path (compiled=False): scipy's steps from Python, the same rows."""
    d = _ball(ball_fmu, h0=1.5)
    slow = d.simulate(t_end=2.0, rtol=1e-9, atol=1e-12, output_interval=0.01)
    assert slow.info["rk45_steps"] == COMPILED
    d2 = Diagram("ball")
    d2.add(FMU("ball", path=ball_fmu, start={"h0": 1.5}, compiled=False))
    python = d2.simulate(t_end=2.0, rtol=1e-9, atol=1e-12, output_interval=0.01)
    assert python.info["rk45_steps"].startswith(FROM_PYTHON + "the plan is not fused")
    _same(slow, python, BALL_NAMES)


def _vdp_ending(out, fmi):
    """Van der Pol whose completedIntegratorStep ends the run once past 5 s."""
    source = "#define M_COMPLETED\n" + VDP_C + \
        "static int m_completed(M *m) { return m->time > 5.0; }\n"
    return build(out, f"VanDerPolEnds{fmi}", fmi, source, VDP_VARS, cs=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_step_hook_ending_the_run_ends_it_as_on_scipys_path(tmp_path, fmi):
    d = Diagram("vdp")
    d.add(FMU("m", path=_vdp_ending(tmp_path, fmi), interface="me"))
    fast, slow = _run(d, t_end=20.0), _run(d, progress=True, t_end=20.0)
    assert fast.info["rk45_steps"] == COMPILED
    assert fast.info["terminated"] == slow.info["terminated"]
    assert 5.0 < fast.info["terminated"]["t"] < 5.5
    _same(fast, slow, ("m.x0", "m.x1"))


def test_a_state_blowing_up_is_named_as_on_scipys_path(tmp_path):
    """x' = 50 x over 20 s passes the overflow bound (1e300) at about 13.8 s."""
    d = Diagram("growth")
    d.add(FMU("m", path=build(tmp_path, "Growth", 2, DAHLQUIST_C, DAHLQUIST_VARS, cs=False),
              interface="me", start={"k": -50.0}))
    messages = []
    for progress in (False, True):
        with pytest.raises(SimulationError) as failed:
            _run(d, progress=progress, t_end=20.0)
        messages.append(str(failed.value))
        rows = failed.value.partial
        assert rows.time.size > 100 and np.all(np.abs(rows["m.x"]) < 1e300)
        assert rows.info["rk45_steps"].startswith(FROM_PYTHON if progress else COMPILED)
    assert messages[0] == messages[1] and "state of block 'm'" in messages[0]


def test_an_rtol_below_scipys_floor_is_raised_as_scipy_raises_it(van_der_pol):
    """rtol 1e-15: scipy takes 100 eps (with a warning); the compiled steps take the same."""
    d = Diagram("vdp")
    d.add(FMU("m", path=van_der_pol[2], interface="me"))
    with pytest.warns(UserWarning, match="rtol"):
        fast = _run(d, t_end=1.0, rtol=1e-15, atol=1e-12)
    with pytest.warns(UserWarning, match="rtol"):
        slow = _run(d, progress=True, t_end=1.0, rtol=1e-15, atol=1e-12)
    assert fast.info["rk45_steps"] == COMPILED
    _same(fast, slow, ("m.x0", "m.x1"))
