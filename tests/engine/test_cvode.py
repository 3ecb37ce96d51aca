"""solver = "CVODE" on engine diagrams (cosim.cvode, cosim.cvode_loop): beside scipy's
Radau and LSODA on the same grid, across sample hits, on the trajectory diagram, and
where it cannot run or the run blows up, and from the command line."""
import os

import numpy as np
import pytest

import cosim
from cosim import cli
from cosim.errors import SimulationError
from cosim_blocks.continuous import Integrator, StateSpace
from cosim_blocks.discrete import ZeroOrderHold
from cosim_blocks.math import Product
from cosim_blocks.sources import Sine, Step

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LINE = os.path.join(ROOT, "diagrams", "trajectory_ab.toml")

def test_cvode_matches_radau_and_lsoda_across_sample_hits():
    d = cosim.Diagram("stiff")
    A = [[-1e4, 0.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, -0.5]]
    d.add(StateSpace("plant", A=A, B=[[1e4], [0.0], [0.0]], C=[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                     D=[[0.0], [0.0]]))
    d.add(Sine("sine", amplitude=1.0, frequency=0.7))
    d.add(ZeroOrderHold("zoh", period=0.05))
    d.connect("sine.y", "zoh.u")
    d.connect("zoh.y", "plant.u")
    d.log("plant.y")
    runs = {s: d.simulate(t_end=1.0, rtol=1e-9, atol=1e-12, output_interval=0.01, solver=s)
            for s in ("CVODE", "Radau", "LSODA")}
    r = runs["CVODE"]
    assert r.info["solver"] == "CVODE" and r.info["jacobian"] == "exact, dense"
    assert r.info["steps"] > 0 and r.info["jacobian_evaluations"] > 0
    for other in ("Radau", "LSODA"):
        np.testing.assert_allclose(r.time, runs[other].time, atol=1e-12)
        np.testing.assert_allclose(r["plant.y"], runs[other]["plant.y"], atol=1e-7)

def test_cvode_runs_the_trajectory_diagram_as_lsoda_does():
    line = cosim.load(LINE)
    r = line.simulate(solver="CVODE", rtol=1e-8, atol=1e-10, output_interval=0.01)
    ref = line.simulate(solver="LSODA", rtol=1e-8, atol=1e-10, output_interval=0.01)
    assert r.info["solver"] == "CVODE"
    for name in r.columns:
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        np.testing.assert_allclose(r[name], ref[name], atol=1e-5 * scale, err_msg=name)

def test_a_state_blowing_up_ends_the_run_naming_its_block():
    """x' = x^2 from x(0) = 1 reaches inf at t = 1: the steps shrink to nothing before it
    (scipy's BDF fails at 0.993 s), and the run stops there with the rows before it."""
    d = cosim.Diagram("blow up")
    d.add(Integrator("x", x0=1.0))
    d.add(Product("sq"))
    d.connect("x.y", "sq.u1")
    d.connect("x.y", "sq.u2")
    d.connect("sq.y", "x.u")
    with pytest.raises(SimulationError) as failed:
        d.simulate(t_end=2.0, output_interval=0.01, solver="CVODE")
    message = str(failed.value)
    assert message.startswith("solver CVODE: no progress at t = 0.99"), message
    assert "block 'x'" in message, message
    rows = failed.value.partial
    assert 95 <= rows.time.size <= 101 and np.all(np.isfinite(rows["x.y"]))

def test_zero_crossings_without_compiled_code_are_refused_saying_which_block():
    d = cosim.Diagram("limited")
    d.add(Integrator("i", x0=0.0, upper=1.0))
    d.add(Step("s", step_time=0.0, initial=0.0, final=1.0))
    d.connect("s.y", "i.u")
    with pytest.raises(SimulationError, match="solver CVODE: block 'i': its zero crossings are "
                                              "not compiled"):
        d.simulate(t_end=2.0, solver="CVODE")

def test_the_command_line_takes_solver_cvode(tmp_path, capsys):
    out = tmp_path / "line.csv"
    assert cli.main(["run", LINE, "--solver", "CVODE", "--out", str(out)]) in (0, None)
    assert out.read_text().splitlines()[0].startswith("time,")
