"""Runs that start at t_start (here 10 s), against fmpy.simulate_fmu row by row, and the
run's relative tolerance given to a Co-Simulation FMU (tests/fmi/cfmu.py FMUs).

The model: x' = cos(t), x(t0) = x0; a time event every 0.5 s from the start adds 1 to x
(jumps counts them); t0 is the start time the FMU was given; tol the tolerance of its
setupExperiment (-1: none)."""
import shutil
import subprocess
import sys

import fmpy
import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.errors import CosimError
from cosim.fmi.block import FMU
from cosim_blocks.discrete import ZeroOrderHold
from tests.fmi.cfmu import Var, build
from tests.fmi.test_conformance import compare_with_fmpy

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

CLOCK_C = r"""
#include <math.h>
#define NX 1
#define NZ 0
enum { X = 0, DX = 1, T0 = 2, X0 = 3, NEXT = 4, TOL = 5, JUMPS = 10 };
static void m_start(M *m) { m->r[X0] = 1.0; }
static void m_init(M *m) {
    m->x[0] = m->r[X0]; m->r[T0] = m->time; m->r[NEXT] = m->time + 0.5; m->i[JUMPS] = 0;
}
static void m_eval(M *m) { m->r[X] = m->x[0]; m->r[DX] = cos(m->time); m->r[TOL] = m->tolerance; }
static void m_der(M *m, double *dx) { dx[0] = cos(m->time); }
static void m_ind(M *m, double *z) {}
static void jump(M *m) { m->x[0] += 1.0; m->i[JUMPS]++; m->r[NEXT] += 0.5; }
static void m_event(M *m) {
    if (m->time >= m->r[NEXT] - 1e-9) { jump(m); m->changed = 1; }
    m->next_defined = 1; m->next_time = m->r[NEXT];
}
static void m_step(M *m, double t, double h) {
    m->x[0] += sin(t + h) - sin(t);
    while (m->r[NEXT] <= t + h + 1e-9) jump(m);
    m->time = t + h;
}
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
"""

CLOCK_VARS = [Var("x0", "Float64", 3, "parameter", "fixed", 1.0),
              Var("x", "Float64", 0, "output", "continuous"),
              Var("der(x)", "Float64", 1, "local", "continuous", derivative=0),
              Var("t0", "Float64", 2, "output", "discrete"),
              Var("tol", "Float64", 5, "output", "discrete"),
              Var("jumps", "Int32", 10, "output", "discrete")]


@pytest.fixture(scope="module")
def clocks(tmp_path_factory):
    out = tmp_path_factory.mktemp("clock")
    return {fmi: build(out, f"Clock{fmi}", fmi, CLOCK_C, CLOCK_VARS) for fmi in (2, 3)}


def _diagram(path, interface):
    d = Diagram("clock")
    d.add(FMU("c", path=path, interface=interface, step=0.1))
    return d


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("interface", ("me", "cs"))
def test_a_run_from_t_start_10_matches_fmpy(clocks, fmi, interface):
    r = _diagram(clocks[fmi], interface).simulate(t_start=10.0, t_end=12.0, rtol=1e-9,
                                                  atol=1e-10, output_interval=0.1)
    assert r.time[0] == 10.0 and r.time[-1] == pytest.approx(12.0)
    assert np.all(r["c.t0"] == 10.0) and r["c.jumps"][-1] == 4
    ref = fmpy.simulate_fmu(clocks[fmi], fmi_type="ModelExchange" if interface == "me" else "CoSimulation",
                            start_time=10.0, stop_time=12.0, output_interval=0.1,
                            relative_tolerance=1e-9)
    compare_with_fmpy(r, ref, ["x", "t0", "jumps"], atol=1e-6, columns=["c.x", "c.t0", "c.jumps"])


def test_sample_hits_count_from_t_start(clocks):
    """A discrete block sampled every 0.3 s starts sampling at t_start (10.0, 10.3, ...)."""
    d = _diagram(clocks[2], "me")
    d.add(ZeroOrderHold("zoh", period=0.3))
    d.connect("c.x", "zoh.u")
    r = d.simulate(t_start=10.0, t_end=11.0, rtol=1e-9, atol=1e-10)
    changes = r.time[1:][np.diff(r["zoh.y"]) != 0]
    np.testing.assert_allclose(changes, [10.3, 10.6, 10.9], atol=1e-9)


def test_t_start_from_the_diagram_file_and_the_command_line(clocks, tmp_path):
    diagram = tmp_path / "clock.toml"
    diagram.write_text(f"""
[simulation]
t_start = 10.0
t_end = 11.0
output_interval = 0.5

[blocks.c]
type = "FMU"
path = "{clocks[2]}"
interface = "cs"
step = 0.1
""")
    from cosim.loader import load
    r = load(diagram).simulate()
    np.testing.assert_allclose(r.time, [10.0, 10.5, 11.0])
    out = tmp_path / "out.csv"
    run = subprocess.run([sys.executable, "-m", "cosim", "run", str(diagram), "--t-start", "10.5",
                          "--out", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 0], [10.5, 11.0])
    assert rows[0, 1 + ["c.x", "c.t0", "c.tol", "c.jumps"].index("c.t0")] == 10.5
    bad = subprocess.run([sys.executable, "-m", "cosim", "run", str(diagram), "--t-start", "11"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and "Traceback" not in bad.stderr
    assert "must be after 't_start'" in bad.stderr


def test_a_stop_time_before_the_start_is_refused(clocks):
    with pytest.raises(CosimError, match="must be after 't_start'"):
        _diagram(clocks[2], "me").simulate(t_start=2.0, t_end=1.0)


@pytest.mark.parametrize("fmi", (2, 3))
def test_co_simulation_gets_the_run_tolerance_as_fmpy_gives_it(clocks, fmi):
    """setupExperiment (FMI 3: enterInitializationMode) of a CS FMU gets rtol; ME none."""
    cs = _diagram(clocks[fmi], "cs").simulate(t_end=0.2, rtol=1e-7)
    ref = fmpy.simulate_fmu(clocks[fmi], fmi_type="CoSimulation", stop_time=0.2, output_interval=0.1,
                            relative_tolerance=1e-7)
    assert cs["c.tol"][0] == 1e-7 and ref["tol"][0] == 1e-7
    me = _diagram(clocks[fmi], "me").simulate(t_end=0.2, rtol=1e-7)
    assert me["c.tol"][0] == -1.0


def test_the_fmu_s_own_tighter_tolerance_is_kept(tmp_path):
    """DefaultExperiment tolerance 1e-9: a run at the default rtol (1e-3) does not loosen it,
    a tighter run's rtol wins."""
    path = build(tmp_path, "Tight", 2, CLOCK_C, CLOCK_VARS,
                 experiment='<DefaultExperiment stopTime="1" tolerance="1e-9" stepSize="0.1"/>')
    assert _diagram(path, "cs").simulate(t_end=0.2)["c.tol"][0] == 1e-9
    assert _diagram(path, "cs").simulate(t_end=0.2, rtol=1e-11)["c.tol"][0] == 1e-11


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_block_s_tolerance_parameter_is_what_the_fmu_gets(clocks, fmi):
    """Parameter tolerance, where set, is the CS FMU's, looser or tighter than the run's rtol."""
    for tolerance in (1e-3, 1e-11):
        d = Diagram("clock")
        d.add(FMU("c", path=clocks[fmi], interface="cs", step=0.1, tolerance=tolerance))
        assert d.simulate(t_end=0.2, rtol=1e-7)["c.tol"][0] == tolerance
