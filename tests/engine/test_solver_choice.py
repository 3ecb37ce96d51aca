"""Issue 15, item 5: every solver finishes a shipped diagram at rtol 1e-3 .. 1e-9, or the engine
refuses it before integrating, saying why (benchmarks/solver_matrix.py times the whole matrix;
here the rules are checked by counting, not by timing)."""
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy import integrate

import cosim
from cosim import modes, simulate as engine
from cosim.errors import SimulationError
from cosim.plan import Plan
from cosim_blocks.continuous import StateSpace
from cosim_blocks.sources import Step

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LINE = os.path.join(ROOT, "diagrams", "trajectory_ab.toml")
MSD = os.path.join(ROOT, "diagrams", "examples", "msd_pid.toml")
EXPLICIT = ("RK45", "RK23", "DOP853")


@pytest.fixture(scope="module")
def line():
    return cosim.load(LINE)


def test_the_stability_limits_are_those_of_the_methods_polynomials():
    """RK23's stability function is 1 + z + z^2/2 + z^3/6 (any 3-stage 3rd-order method),
    RK45's (Dormand-Prince) 1 + z + ... + z^5/120 + z^6/600: |R(-r)| = 1 at the limit."""
    for method, coefficients in (("RK23", [1, 1, 1 / 2, 1 / 6]),
                                 ("RK45", [1, 1, 1 / 2, 1 / 6, 1 / 24, 1 / 120, 1 / 600])):
        r = modes.stability_limit(method)
        assert abs(np.polyval(coefficients[::-1], -r)) == pytest.approx(1.0, abs=1e-9)
        inside = np.linspace(0.01, r - 1e-6, 200)
        assert np.all(np.abs(np.polyval(coefficients[::-1], -inside)) <= 1.0 + 1e-12)
    assert modes.stability_limit("RK23") == pytest.approx(2.5127, abs=1e-4)
    assert modes.stability_limit("RK45") == pytest.approx(3.3066, abs=1e-3)
    assert 6.0 < modes.stability_limit("DOP853") < 6.5


@pytest.mark.parametrize("solver", EXPLICIT)
def test_an_explicit_solver_on_a_stiff_diagram_is_refused_in_one_line(line, solver):
    with pytest.raises(SimulationError) as info:
        line.simulate(solver=solver)
    message = str(info.value)
    assert message.startswith(f"solver {solver} on a stiff diagram (fastest mode 1e+04 1/s in "
                              f"block 'refgen' over 4.5 s: at least ")
    assert message.endswith("use LSODA, BDF or Radau, or solver = \"auto\" (force_solver = true "
                            "runs it anyway)")
    assert "\n" not in message and info.value.partial is None        # before integrating


def test_the_refusal_on_the_command_line_is_error_exit_2():
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", LINE, "--solver", "RK45",
                           "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: solver RK45 on a stiff diagram")
    assert "results until" not in lines[0]                    # nothing was computed to keep


def test_force_solver_runs_it_anyway(line, tmp_path):
    """The override, in Python, in the [simulation] table and on the command line; its value
    must be a bool."""
    r = line.simulate(t_end=0.05, solver="RK45", force_solver=True)
    assert r.info["solver"] == "RK45" and r.time[-1] == pytest.approx(0.05)
    forced = tmp_path / "forced.toml"
    forced.write_text(open(LINE).read().replace('solver = "auto"', 'solver = "RK23"\n'
                                                'force_solver = true\nt_end = 0.05', 1)
                      .replace("t_end = 4.5\n", "", 1))
    assert cosim.load(forced).simulate().info["solver"] == "RK23"
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", LINE, "--solver", "DOP853",
                           "--force-solver", "--t-end", "0.05", "--quiet", "--out",
                           str(tmp_path / "out.csv")], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    with pytest.raises(cosim.CosimError, match="'force_solver' must be true or false, got 'yes'"):
        line.simulate(force_solver="yes")


def test_a_refused_run_would_take_over_20_times_the_work_of_lsoda(line):
    """By counting: RK45 really steps at its stability limit (0.1 s of the line move, scipy's
    RK45 on the plan's own right-hand side), and over the whole run that limit alone means more
    than 20 times the right-hand sides and Jacobians LSODA needs for all of it."""
    plan = Plan(line)
    x0 = plan.initial_state()
    lam = modes.fastest_mode(modes.mode_sizes(plan, x0))
    assert lam == pytest.approx(1e4, rel=1e-6)
    solver = integrate.RK45(plan.rhs, 0.0, x0, 0.1, rtol=1e-3, atol=1e-6)
    steps = 0
    while solver.status == "running":
        solver.step()
        steps += 1
    bound = lam * 0.1 / modes.stability_limit("RK45")
    assert steps >= 0.9 * bound
    whole = lam * line.settings.t_end / modes.stability_limit("RK45") * 6    # 6 stages a step
    lsoda = line.simulate(solver="LSODA").info
    assert whole > 20 * (lsoda["rhs_evaluations"] + lsoda["jacobian_evaluations"])
    assert lam * line.settings.t_end > engine.STIFF_LIMIT       # the rule auto uses too
    assert line.simulate().info["solver"] == "LSODA"


@pytest.mark.parametrize("rtol", (1e-3, 1e-9))
def test_every_solver_finishes_the_small_example(rtol):
    """msd_pid (not stiff): every solver finishes, atol scaled with rtol as in the matrix."""
    d = cosim.load(MSD)
    atol = d.settings.atol * min(1.0, rtol / d.settings.rtol)
    finals = {}
    for solver in ("auto", "RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"):
        r = d.simulate(solver=solver, rtol=rtol, atol=atol)
        assert r.time[-1] == pytest.approx(d.settings.t_end)
        finals[solver] = r["plant.y"][-1]
    assert np.ptp(list(finals.values())) < (1e-2 if rtol == 1e-3 else 1e-6), finals


def test_the_implicit_solvers_finish_the_line_move_at_rtol_1e_9(line):
    """Radau and BDF at rtol 1e-9, atol 1e-12 (0.6 s: the robot at rest, then moving): scipy's
    own Newton tolerance (sqrt(rtol)) stalled Radau at t = 0.015 s after 3e5 right-hand sides;
    with NEWTON_TOL they need a few times LSODA's work and agree with it."""
    runs = {s: line.simulate(t_end=0.6, solver=s, rtol=1e-9, atol=1e-12, output_interval=0.05)
            for s in ("LSODA", "Radau", "BDF")}
    work = {s: r.info["rhs_evaluations"] + r.info["jacobian_evaluations"] for s, r in runs.items()}
    for s in ("Radau", "BDF"):
        assert work[s] < 20 * work["LSODA"], work
        np.testing.assert_allclose(runs[s]["robot.qa[2]"], runs["LSODA"]["robot.qa[2]"],
                                   atol=1e-7)


def test_the_matrix_tool_runs_each_solver_in_a_worker(tmp_path):
    """benchmarks/solver_matrix.py on one diagram, one rtol, two solvers (a smoke test)."""
    from benchmarks import solver_matrix
    out = tmp_path / "matrix.md"
    assert solver_matrix.main(["--diagrams", MSD, "--rtols", "1e-3", "--solvers", "LSODA",
                               "RK45", "--out", str(out)]) == 0
    text = out.read_text()
    assert "| rtol | atol | LSODA | RK45 |" in text
    row = next(line for line in text.splitlines() if line.startswith("| 0.001 | 1e-09 | "))
    assert row.count(" ms (") == 2                   # both finished, with their ratios


def test_a_long_run_of_a_non_stiff_diagram_is_not_stiff():
    """Stiffness is the fastest mode against the slowest the run follows, not the duration:
    msd_pid's modes span 172 times (an 8 h live session may run it with RK45); a lone
    1e13 1/s mode against a 1 s run is stiff."""
    plan = cosim.load(MSD).compile()
    sizes = modes.mode_sizes(plan, plan.initial_state())
    assert modes.stiffness_ratio(sizes, 28800.0) < engine.STIFF_RATIO
    d = cosim.Diagram("lone")
    d.add(Step("u"))
    d.add(StateSpace("fast", A=[[-1e13]], B=[[1e13]], C=[[1.0]], D=[[0.0]]))
    d.connect("u.y", "fast.u")
    lone = d.compile(fast=False)
    sizes = modes.mode_sizes(lone, lone.initial_state())
    assert modes.stiffness_ratio(sizes, 1.0) == pytest.approx(1e13)
