"""`cosim run MODEL.fmu`: an FMU alone with the options of `fmpy simulate` (--input-file,
--start-time, --stop-time, --step-size, --relative-tolerance, --output-variables), row by
row against fmpy.simulate_fmu given the same input file.

The model (tests/fmi/cfmu.py): x' = u, y = 2 u, m = n (n an Integer input); its default
experiment runs from 1 s to 3 s."""
import os
import shutil

import fmpy
import numpy as np
import pytest
from fmpy.util import read_csv

from cosim.cli import main
from cosim.result import Result
from tests.cli.test_cli import cosim
from tests.fmi.cfmu import Var, build
from tests.fmi.test_conformance import compare_with_fmpy

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

TANK_C = r"""
#define NX 1
#define NZ 0
enum { U = 0, X = 1, DX = 2, Y = 3, N = 10, M_OUT = 11 };
static void m_start(M *m) { m->r[U] = 0.0; m->i[N] = 7; }
static void m_init(M *m) { m->x[0] = 0.0; }
static void m_eval(M *m) { m->r[X] = m->x[0]; m->r[DX] = m->r[U]; m->r[Y] = 2.0 * m->r[U]; m->i[M_OUT] = m->i[N]; }
static void m_der(M *m, double *dx) { dx[0] = m->r[U]; }
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->x[0] += m->r[U] * h; m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return vr == N; }
"""

TANK_VARS = [Var("u", "Float64", 0, "input", "continuous", 0.0),
             Var("x", "Float64", 1, "output", "continuous"),
             Var("der(x)", "Float64", 2, "local", "continuous", derivative=1),
             Var("y", "Float64", 3, "output", "continuous"),
             Var("n", "Int32", 10, "input", "discrete", 7),
             Var("m", "Int32", 11, "output", "discrete")]

# steps only (fmpy's Model Exchange sets an input once per output interval: a ramp would be
# held there), and a ramp for Co-Simulation, where both interpolate at communication points
INPUT = "time,u,n\n1.0,0.0,1\n1.5,0.0,1\n1.5,3.0,2\n2.2,3.0,2\n2.2,-1.0,5\n3.0,-1.0,5\n"
RAMP = "time,u,n\n1.0,0.0,1\n1.5,1.0,1\n1.5,3.0,2\n2.2,-1.0,5\n3.0,0.5,5\n"


@pytest.fixture(scope="module")
def tanks(tmp_path_factory):
    out = tmp_path_factory.mktemp("tank")
    experiment = '<DefaultExperiment startTime="1" stopTime="3" stepSize="0.05"/>'
    return {fmi: build(out, f"Tank{fmi}", fmi, TANK_C, TANK_VARS, experiment=experiment)
            for fmi in (2, 3)}


def _run(tmp_path, fmu, *options):
    """The command in this process (its start-up is the slow part of a subprocess)."""
    out = tmp_path / "out.csv"
    assert main(["run", fmu, "--out", str(out), "--quiet", *options]) == 0
    rows = read_csv(str(out))
    names = rows.dtype.names
    return Result(rows["time"], names[1:], np.column_stack([rows[n] for n in names[1:]]))


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("fmi_type", ("ModelExchange", "CoSimulation"))
def test_an_fmu_alone_with_an_input_file_matches_fmpy(tanks, tmp_path, fmi, fmi_type):
    inputs = tmp_path / "Tank_in.csv"
    inputs.write_text(INPUT)
    r = _run(tmp_path, tanks[fmi], "--fmi-type", fmi_type, "--input-file", str(inputs),
             "--relative-tolerance", "1e-8")
    assert r.columns == ["x", "y", "m"]
    assert r.time[0] == 1.0 and r.time[-1] == pytest.approx(3.0)       # the default experiment
    ref = fmpy.simulate_fmu(tanks[fmi], fmi_type=fmi_type, input=read_csv(str(inputs)),
                            relative_tolerance=1e-8)
    compare_with_fmpy(r, ref, ["x", "y", "m"], atol=1e-6)
    assert r["m"][0] == 1 and r["m"][-1] == 5


@pytest.mark.parametrize("fmi_type", ("ModelExchange", "CoSimulation"))
def test_start_stop_step_and_output_variables(tanks, tmp_path, fmi_type):
    inputs = tmp_path / "in.csv"
    inputs.write_text(RAMP if fmi_type == "CoSimulation" else INPUT)
    r = _run(tmp_path, tanks[2], "--fmi-type", fmi_type, "--input-file", str(inputs),
             "--start-time", "1.2", "--stop-time", "2.0", "--step-size", "0.1",
             "--output-variables", "x", "m")
    assert r.columns == ["x", "m"]
    np.testing.assert_allclose(r.time, np.linspace(1.2, 2.0, 9), atol=1e-12)
    ref = fmpy.simulate_fmu(tanks[2], fmi_type=fmi_type, input=read_csv(str(inputs)), start_time=1.2,
                            stop_time=2.0, output_interval=0.1, output=["x", "m"])
    compare_with_fmpy(r, ref, ["x", "m"], atol=1e-5)


def test_inputs_without_a_column_keep_their_start_values(tanks, tmp_path):
    r = _run(tmp_path, tanks[3], "--fmi-type", "CoSimulation")
    ref = fmpy.simulate_fmu(tanks[3], fmi_type="CoSimulation")
    assert np.all(r["m"] == 7)
    compare_with_fmpy(r, ref, ["x", "y", "m"])


@pytest.mark.parametrize("options, message", [
    (("--output-variables", "nothing"), "--output-variables: 'nothing' is no output of"),
    (("--output-variables", "x", "m", "x"), "--output-variables: 'x' is given twice"),
    (("--input-file", "missing.csv"), "--input-file missing.csv: input file not found"),
    (("--input-file", "fifo.csv"), "--input-file fifo.csv: the input file is not a regular file"),
    (("--input-file", "/dev/zero"), "--input-file /dev/zero: the input file is not a regular file"),
    (("--set", "fmu.u=1"), "--set: not for an FMU run alone"),
])
def test_bad_options_are_one_line_errors(tanks, tmp_path, options, message, capsys, monkeypatch):
    """A FIFO or /dev/zero as the input file was read for ever (the header, before FromCSV)."""
    monkeypatch.chdir(tmp_path)
    os.mkfifo(tmp_path / "fifo.csv")
    assert main(["run", tanks[2], *options]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1


def test_the_command_in_its_own_process(tanks, tmp_path):
    out = tmp_path / "out.csv"
    proc = cosim("run", tanks[3], "--stop-time", "1.5", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert read_csv(str(out))["time"][-1] == pytest.approx(1.5)


def test_fmu_options_with_a_diagram_are_refused(tmp_path):
    diagram = tmp_path / "d.toml"
    diagram.write_text('[blocks.c]\ntype = "Constant"\n')
    proc = cosim("run", str(diagram), "--input-file", "x.csv")
    assert proc.returncode == 2 and "--input-file: only for an FMU run alone" in proc.stderr


def test_a_column_that_names_no_input_is_warned(tanks, tmp_path, caplog):
    """fmpy ignores such a column too; a misspelt input name kept its start value unsaid."""
    (tmp_path / "in.csv").write_text("time,uu\n1,5\n3,5\n")
    r = _run(tmp_path, tanks[3], "--input-file", str(tmp_path / "in.csv"))
    assert "column 'uu' names no input of the FMU (inputs: n, u): not used" in caplog.text
    assert np.all(r["y"] == 0.0)
