"""Co-Simulation FMUs stepped from compiled code (cosim/fmi/costep.py) and a plan of them
alone run in the compiled hit loop (cosim/fmi/hits.py), against the fmpy path (parameter
compiled = false) and fmpy.simulate_fmu on the same C FMUs, row by row (FMI 2 and 3):
typed inputs and outputs, FMUs wired to each other at two periods, a loop with a native
block, an output grid, the FMU's request to end, a refused set, a row not finite, the
FMU's log messages, the master's do_step; with native states between the FMU's points
(cosim/fmi/segments.py: scipy's RK45 compiled, cosim/rk45.py), a time event inside an
interval, and an interval handed back to Python."""
import logging
import shutil

import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.errors import SimulationError
from cosim.simulate import Run
from cosim.fmi.block import FMU
from cosim_blocks.continuous import Integrator, TransferFunction
from cosim_blocks.math import Gain, Sum
from cosim_blocks.sources import Constant, Step
from tests.fmi.cfmu import Var, build

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

# x' = -k x + u + n (on) by explicit Euler per doStep; count of steps; flag = x > 0.5;
# ends the simulation after stop_at (> 0; count + 100 then), x infinite after poison (> 0),
# refuses u > limit
STEPPER_C = r"""
#include <math.h>
#define NX 0
#define NZ 0
#define M_CHECK_SET
enum { X = 0, U = 1, K = 4, STOP = 7, LIMIT = 8, POISON = 9 };
enum { N = 2, COUNT = 5 };
enum { ON = 3, FLAG = 6 };
static void m_start(M *m) { m->r[K] = 2.0; m->r[X] = 1.0; m->r[LIMIT] = 1e9; }
static void m_init(M *m) {}
static void m_eval(M *m) { m->b[FLAG] = m->r[X] > 0.5; }
static void m_der(M *m, double *dx) {}
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) {
    double *r = m->r;
    if (r[STOP] > 0 && t + h > r[STOP]) {          /* the part step to stop_at counts 100 */
        m->time = r[STOP]; m->terminate = 1; m->i[COUNT] += 100; return;
    }
    r[X] += h * (-r[K] * r[X] + r[U] + (m->b[ON] ? (double)m->i[N] : 0.0));
    if (r[POISON] > 0 && t + h > r[POISON]) r[X] = INFINITY;
    m->i[COUNT] += 1;
    if (m->i[COUNT] == 3) mlog(m, 1, "third step done");
    m->time = t + h;
}
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return vr == N || vr == ON; }
static int m_check_set(M *m, unsigned vr, double v) {
    if (vr != U || v <= m->r[LIMIT]) return 0;
    mlog(m, 3, "u above its limit");
    return 1;
}
"""
VARS = [Var("x", "Float64", 0, "output", start=1.0), Var("u", "Float64", 1, "input", start=0.0),
        Var("n", "Int32", 2, "input", "discrete", start=0),
        Var("on", "Boolean", 3, "input", "discrete", start=False),
        Var("k", "Float64", 4, "parameter", "fixed", start=2.0),
        Var("count", "Int32", 5, "output", "discrete", start=0),
        Var("flag", "Boolean", 6, "output", "discrete", start=True),
        Var("stop_at", "Float64", 7, "parameter", "fixed", start=0.0),
        Var("limit", "Float64", 8, "parameter", "fixed", start=1e9),
        Var("poison", "Float64", 9, "parameter", "fixed", start=0.0)]


@pytest.fixture(scope="module")
def steppers(tmp_path_factory):
    out = tmp_path_factory.mktemp("steppers")
    return {fmi: build(out, f"stepper{fmi}", fmi, STEPPER_C, VARS, me=False) for fmi in (2, 3)}


def _pair(path, compiled, h_a=0.01, h_b=0.03, grid=None, **start):
    """a.x -> b.u, b.x -> a.u (scaled), constants into the integer and boolean inputs."""
    d = Diagram("pair")
    d.add(FMU("a", path=path, step=h_a, compiled=compiled, start={"k": 1.5, **start}))
    d.add(FMU("b", path=path, step=h_b, compiled=compiled, start={"k": 0.5}))
    d.add(Constant("n", value=2, dtype="int"))
    d.add(Constant("on", value=True, dtype="bool"))
    d.connect("a.x", "b.u")
    d.connect("b.x", "a.u")
    for name in "ab":
        d.connect("n.y", f"{name}.n")
        d.connect("on.y", f"{name}.on")
    d.settings.output_interval = grid
    return d


def _same(fast, slow):
    assert fast.columns == slow.columns
    np.testing.assert_array_equal(fast.time, slow.time)
    np.testing.assert_allclose(fast.data, slow.data, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("grid", [None, 0.02])
def test_wired_fmus_in_the_compiled_hit_loop_match_the_fmpy_path(steppers, fmi, grid):
    fast = _pair(steppers[fmi], True, grid=grid).simulate(t_end=1.0)
    slow = _pair(steppers[fmi], False, grid=grid).simulate(t_end=1.0)
    assert fast.info["fmu_calls"] == {"a": "compiled", "b": "compiled"}
    assert fast.info["hits"] == "compiled" and "hits" not in slow.info
    assert slow.info["fmu_calls"]["a"] == "fmpy (parameter compiled = false)"
    _same(fast, slow)
    assert fast["a.count"][-1] == 100 and fast["b.count"][-1] == 33
    np.testing.assert_array_equal(fast["a.flag"] == 1.0, fast["a.x"] > 0.5)


@pytest.mark.parametrize("fmi", [2, 3])
def test_one_fmu_matches_fmpy_simulate_fmu_row_by_row(steppers, fmi):
    d = Diagram("one")
    d.add(FMU("s", path=steppers[fmi], step=0.01, start={"k": 3.0}))
    d.settings.output_interval = 0.01
    r = d.simulate(t_end=0.5)
    ref = fmpy.simulate_fmu(steppers[fmi], fmi_type="CoSimulation", step_size=0.01, stop_time=0.5,
                            output_interval=0.01, start_values={"k": 3.0},
                            output=["x", "count"], validate=False)
    assert r.info["hits"] == "compiled" and len(ref) == r.time.size
    for t, x, count, row in zip(r.time, r["s.x"], r["s.count"], ref):      # row by row
        assert t == pytest.approx(row["time"], abs=1e-12)
        np.testing.assert_allclose([x, count], [row["x"], row["count"]], rtol=1e-12)


def test_a_loop_with_a_native_block_steps_compiled_between_python_hits(steppers):
    runs = {}
    for compiled in (True, False):
        d = Diagram("loop")
        d.add(FMU("s", path=steppers[2], step=0.01, compiled=compiled))
        d.add(Gain("g", k=-0.7))
        d.connect("s.x", "g.u")
        d.connect("g.y", "s.u")
        runs[compiled] = d.simulate(t_end=1.0)
    assert "hits" not in runs[True].info and runs[True].info["fmu_calls"] == {"s": "compiled"}
    _same(runs[True], runs[False])


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_fmus_request_to_end_ends_both_paths_alike(steppers, fmi):
    fast = _pair(steppers[fmi], True, stop_at=0.255).simulate(t_end=1.0)
    slow = _pair(steppers[fmi], False, stop_at=0.255).simulate(t_end=1.0)
    assert fast.info["terminated"] == slow.info["terminated"]
    assert fast.info["terminated"]["block"] == "a"
    assert fast.info["terminated"]["t"] == pytest.approx(0.255)
    assert fast["a.count"][-1] == 125                   # the outputs after the last step
    _same(fast, slow)
    assert fast.time[-1] == pytest.approx(0.255)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_refused_set_is_the_same_error_on_both_paths(steppers, fmi):
    errors = []
    for compiled in (True, False):
        d = Diagram("refused")
        d.add(FMU("s", path=steppers[fmi], step=0.01, compiled=compiled, start={"limit": 0.5}))
        d.add(Constant("c", value=0.7))
        d.connect("c.y", "s.u")
        with pytest.raises(SimulationError) as info:
            d.simulate(t_end=1.0)
        errors.append(str(info.value))
    assert errors[0] == errors[1]
    assert "setReal" in errors[0] or "setFloat64" in errors[0]
    assert "failed with status error: u above its limit" in errors[0]


def test_a_row_not_finite_stops_both_paths_alike(steppers):
    results = []
    for compiled in (True, False):
        with pytest.raises(SimulationError) as info:
            _pair(steppers[3], compiled, poison=0.3).simulate(t_end=1.0)
        results.append(info.value)
    assert str(results[0]) == str(results[1])
    assert "signal 'a.x' is not finite" in str(results[0])
    _same(results[0].partial, results[1].partial)
    assert results[0].partial.time[-1] == pytest.approx(0.31)


def test_the_fmus_messages_reach_the_logger_from_compiled_code(steppers, caplog):
    d = Diagram("log")
    d.add(FMU("s", path=steppers[2], step=0.01))
    with caplog.at_level(logging.WARNING, logger="cosim"):
        r = d.simulate(t_end=0.1)
    assert r.info["hits"] == "compiled"
    assert any("FMU warning: third step done" in m for m in caplog.messages)


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_masters_do_step_is_compiled_and_gives_the_fmpy_paths_outputs(steppers, fmi):
    outputs = []
    for compiled in (True, False):
        fmu = FMU("s", path=steppers[fmi], step=0.01, compiled=compiled)
        fmu.experiment(0.0, 1.0, 1e-6)
        fmu.initialize(0.0)
        fmu.leave_initialization(0.0, (np.array([0.2]), np.array([1.0]), np.array([1.0])))
        try:
            outputs.append([fmu.do_step(0.01 * k, 0.01, np.array([0.2 * k, 3.0, 1.0])).copy()
                            for k in range(5)])
        finally:
            fmu.finalize()
    np.testing.assert_array_equal(outputs[0], outputs[1])
    assert outputs[0][-1][1] == 5                      # count


# -- with a native continuous part: RK45 intervals and the hits compiled (segments.py) ------
def _plant(path, compiled, grid=None, step_time=0.355, integrator=False, **start):
    """s.x -> lag 1/(0.1 s + 1) (or an integrator) -> Sum(step - lag) -> s.u: states between
    the FMU's points, and a time event of the Step in the middle of an interval."""
    d = Diagram("plant")
    d.add(FMU("s", path=path, step=0.01, compiled=compiled, start={"k": 1.5, **start}))
    d.add(Integrator("lag") if integrator else TransferFunction("lag", num=[1.0], den=[0.1, 1.0]))
    d.add(Step("ref", step_time=step_time, initial=0.0, final=1.0))
    d.add(Sum("err", signs="+-"))
    d.add(Constant("n", value=1, dtype="int"))
    d.add(Constant("on", value=False, dtype="bool"))
    for src, dst in (("s.x", "lag.u"), ("ref.y", "err.u1"), ("lag.y", "err.u2"),
                     ("err.y", "s.u"), ("n.y", "s.n"), ("on.y", "s.on")):
        d.connect(src, dst)
    d.settings.solver, d.settings.rtol, d.settings.output_interval = "RK45", 1e-5, grid
    return d


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("grid", [None, 0.025])
def test_native_states_between_the_points_match_the_fmpy_path(steppers, fmi, grid):
    fast = _plant(steppers[fmi], True, grid).simulate(t_end=1.0)
    slow = _plant(steppers[fmi], False, grid).simulate(t_end=1.0)
    assert fast.info["hits"] == "compiled" and "hits" not in slow.info
    assert fast.info["rhs_evaluations"] == slow.info["rhs_evaluations"]     # step for step
    _same(fast, slow)
    assert fast["lag.y"][-1] > 0.1 and fast["err.y"][(fast.time > 0.1) & (fast.time < 0.35)].max() < 0.0


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_an_interval_whose_error_is_not_finite_is_left_to_scipy(steppers, monkeypatch):
    """The FMU's output turns infinite at a point: the interval after it goes back to
    Python (its error norm is not finite), where scipy's steps shrink until it fails: the
    same rows and the same error on both paths."""
    errors, python = [], {True: [], False: []}
    integrate = Run._integrate
    for compiled in (True, False):
        monkeypatch.setattr(Run, "_integrate", lambda self, method, t0, *a, c=compiled:
                            python[c].append(t0) or integrate(self, method, t0, *a))
        d = _plant(steppers[2], compiled, integrator=True, poison=0.2)
        d.log("lag.y", "err.y")                          # not the FMU's output
        with pytest.raises(SimulationError) as info:
            d.simulate(t_end=1.0)
        errors.append(info.value)
    assert str(errors[0]) == str(errors[1])
    assert "solver RK45 failed at t = 0.21" in str(errors[0])
    assert errors[0].partial.info["hits"] == "compiled"
    _same(errors[0].partial, errors[1].partial)
    assert python[True] == pytest.approx([0.0, 0.21])   # the first interval, the one handed back
    assert len(python[False]) == 22


def test_the_fmus_request_to_end_between_native_states(steppers):
    fast = _plant(steppers[3], True, stop_at=0.505).simulate(t_end=1.0)
    slow = _plant(steppers[3], False, stop_at=0.505).simulate(t_end=1.0)
    assert fast.info["terminated"] == slow.info["terminated"]
    _same(fast, slow)
    assert fast["s.count"][-1] == 150 and fast.time[-1] == pytest.approx(0.505)
