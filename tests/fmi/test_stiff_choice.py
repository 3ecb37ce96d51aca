"""auto's solver on a problem that becomes stiff after the start: the Robertson problem
(the Reference FMU Roberts, here written in C with tests/fmi/cfmu.py), FMI 3, Model
Exchange, with its two event indicators y1 - 1e-4 and y3 - 1e-2 (events that change
nothing). At t = 1e-5 its fastest mode is 0.04 1/s; from 1e-3 s on it is about 1e4 1/s.

    y1' = -0.04 y1 + 1e4 y2 y3,  y2' = 0.04 y1 - 1e4 y2 y3 - 3e7 y2^2,  y3 = 1 - y1 - y2

Over 1e2 s auto's first choice, RK45, crawls at its stability limit (100 s here before the
fix; it now finds the problem stiff after 10 steps and CVODE takes over, or LSODA where
CVODE cannot take the events in compiled code); over the default experiment (1e-5 to 1e8 s)
LSODA fails after the event at 2e7 s (Radau goes on from there), CVODE goes past it.
fmpy (CVode at rtol 1e-8, or 1e-6 over 1e8 s: its absolute tolerance is rtol
times the states' nominal values, 1 here) is the reference, row by row."""
import contextlib
import shutil
import warnings

import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim_blocks.continuous import Integrator
from cosim_blocks.sources import Step
from tests.fmi.cfmu import Var, build

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

ROBERTS_C = r"""
#define NX 2
#define NZ 2
enum { Y1 = 0, DY1 = 1, Y2 = 2, DY2 = 3, Y3 = 4 };
static void m_start(M *m) {}
static void m_init(M *m) { m->x[0] = 1.0; m->x[1] = 0.0; }
static void m_eval(M *m) {
    m->r[Y1] = m->x[0]; m->r[Y2] = m->x[1]; m->r[Y3] = 1.0 - m->x[0] - m->x[1];
}
static void m_der(M *m, double *dx) {
    double y1 = m->x[0], y2 = m->x[1], y3 = 1.0 - y1 - y2;
    dx[0] = -0.04 * y1 + 1e4 * y2 * y3;
    dx[1] = 0.04 * y1 - 1e4 * y2 * y3 - 3e7 * y2 * y2;
}
static void m_ind(M *m, double *z) { z[0] = m->x[0] - 1e-4; z[1] = 1.0 - m->x[0] - m->x[1] - 1e-2; }
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""

ROBERTS_VARS = [Var("y1", "Float64", 0, "output", "continuous"),
                Var("der(y1)", "Float64", 1, "local", "continuous", derivative=0),
                Var("y2", "Float64", 2, "output", "continuous"),
                Var("der(y2)", "Float64", 3, "local", "continuous", derivative=2),
                Var("y3", "Float64", 4, "output", "continuous")]
T_START, RTOL = 1e-5, 1e-4


@pytest.fixture(scope="module")
def roberts(tmp_path_factory):
    return build(tmp_path_factory.mktemp("roberts"), "Roberts", 3, ROBERTS_C, ROBERTS_VARS, nz=2,
                 cs=False)


def _run(path, t_end, reference_rtol, compiled=True, native_limit=False):
    """The run under auto and fmpy's; native_limit: with an integrator held below 1 beside
    the FMU (zero crossings without compiled code: CVODE cannot take the plan)."""
    d = Diagram("roberts")
    d.add(FMU("r", path=path, interface="me", compiled=compiled))
    if native_limit:
        d.add(Integrator("i", x0=0.0, upper=1.0))
        d.add(Step("s", step_time=0.0, initial=0.0, final=0.0))
        d.connect("s.y", "i.u")
    d.log("r.y1", "r.y2", "r.y3")
    interval = t_end / 500
    result = d.simulate(t_start=T_START, t_end=t_end, rtol=RTOL, atol=1e-10,
                        output_interval=interval)
    reference = fmpy.simulate_fmu(path, fmi_type="ModelExchange", start_time=T_START,
                                  stop_time=t_end, output_interval=interval,
                                  relative_tolerance=reference_rtol, record_events=False)
    return result, reference


def _agree(result, reference):
    """Row by row on the grid before t_end (where each ends on its own rule): y1 and y3
    within 1e-3, y2 within 1e-3 of its peak."""
    n = min(len(reference), len(result.time)) - 1
    assert n >= 498
    np.testing.assert_allclose(result.time[:n], reference["time"][:n], rtol=1e-12)
    for name, scale in (("y1", 1.0), ("y2", 4e-5), ("y3", 1.0)):
        assert np.max(np.abs(result[f"r.{name}"][:n] - reference[name][:n])) < 1e-3 * scale, name


@pytest.mark.parametrize("native_limit, stiff", ((False, "CVODE"), (True, "LSODA")),
                         ids=("fmu-alone", "native-limit-beside"))
def test_auto_gives_way_to_a_stiff_solver_where_the_problem_becomes_stiff(roberts, native_limit,
                                                                         stiff):
    """CVODE where it takes every zero crossing in compiled code, else LSODA."""
    result, reference = _run(roberts, 1e2, 1e-8, native_limit=native_limit)
    assert result.info["fastest_mode"] < 1.0          # at the start: not stiff
    assert result.info["solver"] == stiff
    retry, = result.info["solver_retries"]
    assert retry["how"] == f"auto: {stiff} instead of RK45 (stiff)" and retry["t"] == T_START
    assert retry["why"].endswith("after 10 steps")
    _agree(result, reference)


def test_auto_with_cvode_goes_past_the_event_where_lsoda_fails(roberts):
    result, reference = _run(roberts, 1e8, 1e-6)       # CVode's mxstep stops at 1e-8
    _agree(result, reference)
    assert result.info["solver"] == "CVODE"
    assert [r["how"] for r in result.info["solver_retries"]] in (
        [], ["auto: CVODE instead of RK45 (stiff)"])


LSODA_FAILS = "lsoda: Repeated convergence failures"


@contextlib.contextmanager
def _quiet(message):
    """scipy's UserWarning `message` ignored inside, if it comes."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=message, category=UserWarning)
        yield


@pytest.mark.parametrize("compiled", (True, False), ids=("compiled", "fmpy-path"))
def test_auto_goes_on_with_radau_where_lsoda_fails_after_an_event(roberts, compiled):
    """LSODA (a native integrator's limit beside the FMU keeps CVODE out); its failure on
    the compiled path is scipy's UserWarning, expected here; on the fmpy path (its Jacobian
    from differences) LSODA may pass the event or warn as it fails."""
    failing = pytest.warns(UserWarning, match=LSODA_FAILS) if compiled else _quiet(LSODA_FAILS)
    with failing:
        result, reference = _run(roberts, 1e8, 1e-6, compiled, native_limit=True)
    _agree(result, reference)
    if not compiled:            # the fmpy path's Jacobian (differences) takes LSODA past the event
        assert result.info["solver"] in ("LSODA", "Radau")
        return
    assert result.info["solver"] == "Radau"
    *before, carried, radau = result.info["solver_retries"]       # before: RK45 -> LSODA
    assert [r["how"] for r in before] in ([], ["auto: LSODA instead of RK45 (stiff)"])
    assert carried["how"] == "without the last step size"
    assert radau["how"] == "auto: Radau instead of LSODA" and radau["why"].startswith(
        "solver LSODA failed")
    assert 1.9e7 < radau["t"] == carried["t"] < 2.2e7                # the event y1 = 1e-4


def test_a_solver_set_by_the_user_is_not_replaced(roberts):
    d = Diagram("roberts")
    d.add(FMU("r", path=roberts, interface="me"))
    result = d.simulate(t_start=T_START, t_end=1.0, rtol=RTOL, atol=1e-10, solver="RK45")
    assert result.info["solver"] == "RK45" and "solver_retries" not in result.info
