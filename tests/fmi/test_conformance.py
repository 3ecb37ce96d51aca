"""FMI conformance against fmpy.simulate_fmu on small C FMUs (tests/fmi/cfmu.py): time
events without states, event values at grid points, discrete inputs, inputs during the
initialization, termination asked by the FMU, FMI 3 arrays, Float32 and Int64."""
import shutil
import subprocess
import sys

import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim.result import Result
from cosim_blocks.sources import Constant, Step
from tests.fmi.cfmu import Var, build, fmpy_rows

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

# -- a counter without continuous states: count += 1 at every time event k * period ------
COUNTER_C = r"""
#define NX 0
#define NZ 0
#define M_COMPLETED
enum { PERIOD = 0, NEXT = 1, Y = 2, U = 3, W = 4, STOP_TIME = 5, COUNT = 10, STOP = 11 };
static int m_completed(M *m) { return m->r[STOP_TIME] > 0 && m->time >= m->r[STOP_TIME]; }
static void m_start(M *m) { m->r[PERIOD] = 1.0; m->i[STOP] = 0; }
static void m_init(M *m) { m->i[COUNT] = 0; m->r[NEXT] = m->time + m->r[PERIOD]; }
static void m_eval(M *m) { m->r[Y] = 0.5 * m->i[COUNT]; m->r[W] = 2.0 * m->r[U]; }
static void m_der(M *m, double *dx) {}
static void m_ind(M *m, double *z) {}
static int tick(M *m) {                 /* one counted event; 1: the FMU asks to terminate */
    m->i[COUNT]++;
    m->r[NEXT] += m->r[PERIOD];
    return m->i[STOP] > 0 && m->i[COUNT] >= m->i[STOP];
}
static void m_event(M *m) {
    if (m->time >= m->r[NEXT] - 1e-9) m->terminate = tick(m);
    m->next_defined = 1;
    m->next_time = m->r[NEXT];
}
static void m_step(M *m, double t, double h) {
    while (m->r[NEXT] <= t + h + 1e-9) {
        m->time = m->r[NEXT];
        if (tick(m)) { m->terminate = 1; return; }
    }
    m->time = t + h;
}
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""

COUNTER_VARS = [Var("period", "Float64", 0, "parameter", "fixed", 1.0),
                Var("y", "Float64", 2, "output", "discrete"),
                Var("u", "Float64", 3, "input", "continuous", 0.0),
                Var("w", "Float64", 4, "output", "continuous"),
                Var("stop_time", "Float64", 5, "parameter", "fixed", 0.0),
                Var("count", "Int32", 10, "output", "discrete"),
                Var("stop_at", "Int32", 11, "parameter", "fixed", 0)]


@pytest.fixture(scope="module")
def counters(tmp_path_factory):
    out = tmp_path_factory.mktemp("counter")
    return {fmi: build(out, f"Counter{fmi}", fmi, COUNTER_C, COUNTER_VARS) for fmi in (2, 3)}


def compare_with_fmpy(result, reference, names, atol=1e-9, columns=None):
    """Every row of the engine's result against fmpy's row at that time (after its events)."""
    rows = fmpy_rows(reference, names)
    assert len(result.time) > 2
    for k, t in enumerate(result.time):
        key = min(rows, key=lambda s: abs(s - t))
        assert abs(key - t) < 1e-9, f"fmpy has no row at t = {t}"
        mine = [result[c][k] for c in (columns or names)]
        np.testing.assert_allclose(mine, rows[key], atol=atol, err_msg=f"t = {t}")


def _counter_diagram(path, interface, **params):
    d = Diagram("counter")
    d.add(FMU("c", path=path, interface=interface, **params))
    d.add(Constant("u0", value=1.5))
    d.connect("u0.y", "c.u")
    return d


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("grid", (0.25, None), ids=("grid", "steps"))
def test_time_events_without_states_are_handled(counters, fmi, grid):
    """Item 1: the diagram has no continuous state; each time event is still an event."""
    d = _counter_diagram(counters[fmi], "me")
    r = d.simulate(t_end=3.5, output_interval=grid or None)
    assert r["c.count"][-1] == 3
    ref = fmpy.simulate_fmu(counters[fmi], fmi_type="ModelExchange", stop_time=3.5,
                            output_interval=0.25, input=np.array([(0.0, 1.5), (3.5, 1.5)],
                                                                 dtype=[("time", float), ("u", float)]))
    compare_with_fmpy(r, ref, ["count", "y", "w"], columns=["c.count", "c.y", "c.w"])
    for te in (1.0, 2.0, 3.0):                         # an event time is a recorded point
        assert np.min(np.abs(r.time - te)) < 1e-12


@pytest.mark.parametrize("fmi", (2, 3))
def test_events_on_grid_points_log_the_right_limit(counters, fmi):
    """Item 5: at a grid point with an event, FMU and Step block both log the value after it."""
    d = _counter_diagram(counters[fmi], "me")
    d.add(Step("s", step_time=2.0, initial=0.0, final=1.0))
    r = d.simulate(t_end=3.0, output_interval=0.5)
    np.testing.assert_array_equal(r.time, np.arange(7) * 0.5)
    np.testing.assert_array_equal(r["c.count"], [0, 0, 1, 1, 2, 2, 3])
    np.testing.assert_array_equal(r["s.y"], [0, 0, 0, 0, 1, 1, 1])


@pytest.mark.parametrize("fmi", (2, 3))
def test_co_simulation_inputs_are_applied_before_leaving_the_initialization(counters, fmi):
    """Item 3: w = 2 u from the first row on, as in fmpy (inputs set in initialization mode)."""
    r = _counter_diagram(counters[fmi], "cs", step=0.25).simulate(t_end=2.0)
    assert r["c.w"][0] == 3.0
    ref = fmpy.simulate_fmu(counters[fmi], fmi_type="CoSimulation", stop_time=2.0, output_interval=0.25,
                            input=np.array([(0.0, 1.5), (2.0, 1.5)], dtype=[("time", float), ("u", float)]))
    compare_with_fmpy(r, ref, ["count", "w"], columns=["c.count", "c.w"])


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("interface", ("me", "cs"))
def test_termination_asked_by_the_fmu_ends_the_run_normally(counters, fmi, interface, caplog):
    """Item 4: FMI 2 CS Discard + fmi2Terminated, FMI 3 CS terminateSimulation with early
    return, ME terminateSimulation in the event iteration: every row up to the end."""
    d = _counter_diagram(counters[fmi], interface, start={"period": 0.75, "stop_at": 2},
                         **({"step": 0.4} if interface == "cs" else {}))
    with caplog.at_level("WARNING", logger="cosim"):
        r = d.simulate(t_end=5.0, output_interval=0.4 if interface == "me" else None)
    assert any("the FMU ended the simulation at t = 1.5 s" in m for m in caplog.messages)
    assert r.info["terminated"] == {"block": "c", "t": pytest.approx(1.5)}
    assert r.time[-1] == pytest.approx(1.5) and r["c.count"][-1] == (2 if interface == "cs" else 1)
    ref = fmpy.simulate_fmu(counters[fmi], fmi_type="CoSimulation" if interface == "cs" else "ModelExchange",
                            stop_time=5.0, output_interval=0.4, early_return_allowed=True,
                            start_values={"period": 0.75, "stop_at": 2},
                            input=np.array([(0.0, 1.5), (5.0, 1.5)], dtype=[("time", float), ("u", float)]))
    assert ref["time"][-1] == pytest.approx(1.5)
    compare_with_fmpy(r, ref, ["count", "w"], columns=["c.count", "c.w"])


@pytest.mark.parametrize("fmi", (2, 3))
def test_termination_from_completed_integrator_step(counters, fmi):
    """ME: completedIntegratorStep's terminateSimulation after the step to t = 1.5 s (fmpy
    stops without a row there; the engine writes that last row too)."""
    d = _counter_diagram(counters[fmi], "me", start={"stop_time": 1.3})
    r = d.simulate(t_end=5.0, max_step=0.25)
    assert r.info["terminated"] == {"block": "c", "t": 1.5} and r.time[-1] == 1.5
    ref = fmpy.simulate_fmu(counters[fmi], fmi_type="ModelExchange", stop_time=5.0, output_interval=0.25,
                            start_values={"stop_time": 1.3},
                            input=np.array([(0.0, 1.5), (5.0, 1.5)], dtype=[("time", float), ("u", float)]))
    assert ref["time"][-1] == 1.25
    keep = r.time <= 1.25
    compare_with_fmpy(Result(r.time[keep], r.columns, r.data[keep]), ref, ["count", "w"],
                      columns=["c.count", "c.w"])


def test_termination_from_the_command_line_exits_0(counters, tmp_path):
    diagram = tmp_path / "counter.toml"
    diagram.write_text(f"""
connections = ["u0.y -> c.u"]

[simulation]
t_end = 5.0

[blocks.c]
type = "FMU"
path = "{counters[2]}"
interface = "cs"
step = 0.4
start = {{period = 0.75, stop_at = 2}}

[blocks.u0]
type = "Constant"
value = 1.5
""")
    out = tmp_path / "out.csv"
    run = subprocess.run([sys.executable, "-m", "cosim", "run", str(diagram), "--out", str(out)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "notice: block 'c'" in run.stderr and "ended the simulation at t = 1.5 s" in run.stderr
    last = out.read_text().strip().splitlines()[-1].split(",")
    assert float(last[0]) == pytest.approx(1.5)


# -- discrete inputs: Integer n and Boolean on drive a state, x' = on ? n : 0 ------------
SWITCH_C = r"""
#define NX 1
#define NZ 0
enum { X = 0, DX = 1, N = 10, M_OUT = 11, ON = 20, OFF = 21 };
static void m_start(M *m) { m->i[N] = 0; m->b[ON] = 0; }
static void m_init(M *m) { m->x[0] = 0.0; }
static void m_eval(M *m) {
    m->r[X] = m->x[0]; m->r[DX] = m->b[ON] ? (double)m->i[N] : 0.0;
    m->i[M_OUT] = m->b[ON] ? m->i[N] : 0; m->b[OFF] = !m->b[ON];
}
static void m_der(M *m, double *dx) { m_eval(m); dx[0] = m->r[DX]; }
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m_eval(m); m->x[0] += h * m->r[DX]; m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return vr == N || vr == ON; }
"""

SWITCH_VARS = [Var("x", "Float64", 0, "output", "continuous"),
               Var("der(x)", "Float64", 1, "local", "continuous", derivative=0),
               Var("n", "Int32", 10, "input", "discrete", 0),
               Var("m", "Int32", 11, "output", "discrete"),
               Var("on", "Boolean", 20, "input", "discrete", False),
               Var("off", "Boolean", 21, "output", "discrete")]


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("interface", ("me", "cs"))
def test_discrete_inputs_are_set_in_event_mode(fmi, interface, tmp_path):
    """Item 2: Integer and Boolean inputs driven by typed steps; each change is an event
    (Model Exchange); Co-Simulation sets them before doStep (x advances by Euler steps)."""
    path = build(tmp_path, f"Switch{fmi}", fmi, SWITCH_C, SWITCH_VARS)
    d = Diagram("switch")
    d.add(FMU("s", path=path, interface=interface, step=0.25))
    d.add(Step("n", step_time=1.0, initial=2, final=5, dtype="int"))
    d.add(Step("on", step_time=2.0, initial=False, final=True, dtype="bool"))
    d.connect("n.y", "s.n")
    d.connect("on.y", "s.on")
    r = d.simulate(t_end=3.0, output_interval=0.25, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r["s.x"], np.maximum(r.time - 2.0, 0.0) * 5.0, atol=1e-9)
    if interface == "me":        # a CS output at t is the FMU's after the step to t
        assert np.array_equal(r["s.m"], np.where(r.time >= 2.0, 5, 0))
    signals = np.array([(0.0, 2, False), (1.0, 2, False), (1.0, 5, False), (2.0, 5, False),
                        (2.0, 5, True), (3.0, 5, True)], dtype=[("time", float), ("n", np.int32), ("on", bool)])
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange" if interface == "me" else "CoSimulation",
                            stop_time=3.0, output_interval=0.25, input=signals, relative_tolerance=1e-10)
    compare_with_fmpy(r, ref, ["x", "m", "off"], atol=1e-7, columns=["s.x", "s.m", "s.off"])


# -- FMI 3 arrays, Float32 and Int64: x' = A x + B u, y = [x; x1 + u1] ------------------
ARRAY_C = r"""
#define NX 2
#define NZ 0
enum { A = 0, U = 4, X = 6, DX = 8, Y = 10, K32 = 20, Y32 = 21, BIG = 30, OFFSET = 31 };
static void m_start(M *m) {
    m->r[A] = 0; m->r[A + 1] = 1; m->r[A + 2] = -4; m->r[A + 3] = -0.4;
    m->r[U] = 1.0; m->r[U + 1] = 2.0; m->f[K32] = 0.1f; m->i[OFFSET] = 1099511627776LL;
}
static void m_init(M *m) { m->x[0] = 1.0; m->x[1] = 0.0; }
static void m_eval(M *m) {
    const double *a = &m->r[A], *u = &m->r[U], *x = m->x;
    m->r[X] = x[0]; m->r[X + 1] = x[1];
    m->r[DX] = a[0] * x[0] + a[1] * x[1];
    m->r[DX + 1] = a[2] * x[0] + a[3] * x[1] + u[0] + 0.5 * u[1];
    m->r[Y] = x[0]; m->r[Y + 1] = x[1]; m->r[Y + 2] = x[0] + u[0];
    m->f[Y32] = m->f[K32] * (float)x[0];
    m->i[BIG] = m->i[OFFSET] + 3;
}
static void m_der(M *m, double *dx) { m_eval(m); dx[0] = m->r[DX]; dx[1] = m->r[DX + 1]; }
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) {        /* 100 explicit Euler substeps */
    for (int k = 0; k < 100; k++) { m_eval(m); m->x[0] += h / 100 * m->r[DX]; m->x[1] += h / 100 * m->r[DX + 1]; }
    m->time = t + h;
}
static int m_size(unsigned vr) { return vr == A ? 4 : vr == U || vr == X || vr == DX ? 2 : vr == Y ? 3 : 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""

ARRAY_VARS = [Var("A", "Float64", 0, "parameter", "fixed", [0, 1, -4, -0.4], dims=(2, 2)),
              Var("u", "Float64", 4, "input", "continuous", [1.0, 2.0], dims=(2,)),
              Var("x", "Float64", 6, "local", "continuous", [1.0, 0.0], dims=(2,)),
              Var("der(x)", "Float64", 8, "local", "continuous", dims=(2,), derivative=6),
              Var("y", "Float64", 10, "output", "continuous", dims=(3,)),
              Var("k32", "Float32", 20, "parameter", "fixed", 0.1),
              Var("y32", "Float32", 21, "output", "continuous"),
              Var("big", "Int64", 30, "output", "discrete"),
              Var("offset", "Int64", 31, "parameter", "fixed", 1099511627776)]


@pytest.fixture(scope="module")
def array_fmu(tmp_path_factory):
    return build(tmp_path_factory.mktemp("arrays"), "StateSpace3", 3, ARRAY_C, ARRAY_VARS)


def test_array_variables_are_ports_of_their_shape(array_fmu):
    """Item 7: u[2] and y[3] are one port each; Float32 and Int64 keep their dtype."""
    fmu = FMU("ss", path=array_fmu, interface="me")
    assert [(p.name, p.size, p.dtype) for p in fmu.inputs] == [("u", 2, "float64")]
    assert [(p.name, p.size, p.dtype) for p in fmu.outputs] == [
        ("y", 3, "float64"), ("y32", 1, "float32"), ("big", 1, "int64")]
    assert fmu.n_states == 2


@pytest.mark.parametrize("start", ({}, {"A": [[0, 1], [-9, -0.6]], "k32": 0.25}))
def test_a_state_space_fmu_with_arrays_matches_fmpy(array_fmu, start):
    d = Diagram("arrays")
    d.add(FMU("ss", path=array_fmu, start=start, interface="me"))
    d.add(Constant("u", value=[1.0, 2.0]))
    d.connect("u.y", "ss.u")
    r = d.simulate(t_end=2.0, output_interval=0.1, rtol=1e-10, atol=1e-12)
    ref = fmpy.simulate_fmu(array_fmu, fmi_type="ModelExchange", stop_time=2.0, output_interval=0.1,
                            relative_tolerance=1e-10,
                            start_values={k: np.ravel(v).tolist() if isinstance(v, list) else v
                                          for k, v in start.items()})
    assert ref["y"].shape[1:] == (3,)
    rows = fmpy_rows(ref, ["y", "y32", "big"])
    for k, t in enumerate(r.time):
        y, y32, big = rows[min(rows, key=lambda s: abs(s - t))]
        np.testing.assert_allclose([r[f"ss.y[{i + 1}]"][k] for i in range(3)], y, atol=1e-7)
        np.testing.assert_allclose(r["ss.y32"][k], y32, rtol=1e-6, atol=1e-7)
        assert r["ss.big"][k] == big == 2**40 + 3


def test_arrays_in_co_simulation_match_fmpy_exactly(array_fmu):
    """The same FMU stepped by its own Euler integrator: array inputs set before each doStep."""
    d = Diagram("arrays")
    d.add(FMU("ss", path=array_fmu, interface="cs", step=0.1, start={"A": [[0, 1], [-9, -0.6]]}))
    d.add(Step("u", step_time=0.5, initial=[1.0, 2.0], final=[-1.0, 0.0]))
    d.connect("u.y", "ss.u")
    r = d.simulate(t_end=2.0)
    signals = np.array([(0.0, (1.0, 2.0)), (0.5, (1.0, 2.0)), (0.5, (-1.0, 0.0)), (2.0, (-1.0, 0.0))],
                       dtype=[("time", float), ("u", float, (2,))])
    ref = fmpy.simulate_fmu(array_fmu, fmi_type="CoSimulation", stop_time=2.0, output_interval=0.1,
                            start_values={"A": [0, 1, -9, -0.6]}, input=signals)
    rows = fmpy_rows(ref, ["y"])
    for k, t in enumerate(r.time):
        np.testing.assert_allclose([r[f"ss.y[{i + 1}]"][k] for i in range(3)],
                                   rows[min(rows, key=lambda s: abs(s - t))][0], atol=1e-12)


def test_an_array_start_value_of_the_wrong_size_is_refused(array_fmu):
    from cosim.fmi.errors import FMUError
    with pytest.raises(FMUError, match="start value of array 'A' needs a list of 4 values"):
        FMU("ss", path=array_fmu, start={"A": [1, 2, 3]})


# -- initial states from an input: x(0) = u, x' = -x --------------------------------------
FOLLOWER_C = r"""
#define NX 1
#define NZ 0
enum { U = 0, X = 1, DX = 2 };
static void m_start(M *m) { m->r[U] = 0.0; }
static void m_init(M *m) { m->x[0] = m->r[U]; }
static void m_eval(M *m) { m->r[X] = m->x[0]; m->r[DX] = -m->x[0]; }
static void m_der(M *m, double *dx) { dx[0] = -m->x[0]; }
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""


@pytest.mark.parametrize("fmi", (2, 3))
def test_model_exchange_initial_states_come_from_the_inputs(fmi, tmp_path):
    """Item 3 for Model Exchange: the input is set before exitInitializationMode, so x(0) = u."""
    path = build(tmp_path, f"Follower{fmi}", fmi, FOLLOWER_C,
                 [Var("u", "Float64", 0, "input", "continuous", 0.0), Var("x", "Float64", 1, "output"),
                  Var("der(x)", "Float64", 2, "local", derivative=1)], cs=False)
    d = Diagram("follower")
    d.add(Constant("u0", value=2.0))
    d.add(FMU("f", path=path))
    d.connect("u0.y", "f.u")
    r = d.simulate(t_end=1.0, output_interval=0.1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r["f.x"], 2.0 * np.exp(-r.time), atol=1e-8)
    ref = fmpy.simulate_fmu(path, stop_time=1.0, output_interval=0.1, relative_tolerance=1e-10,
                            input=np.array([(0.0, 2.0), (1.0, 2.0)], dtype=[("time", float), ("u", float)]))
    compare_with_fmpy(r, ref, ["x"], atol=1e-7, columns=["f.x"])
