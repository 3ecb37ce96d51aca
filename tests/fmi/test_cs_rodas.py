"""ROS34PW2 (cosim/rosw.py, auto's) and Rodas3 (cosim/rodas.py) between the communication
points of compiled Co-Simulation FMUs (cosim/fmi/segments.py): against scipy's Radau and LSODA
on a small stiff loop with a C FMU and on the joint step with the robot's exported CS FMU,
auto's choice, the Jacobians ROS34PW2 keeps, the output grid inside an interval, the fallback
where the loop cannot run and an interval handed back to Radau; the result's info says which
path ran."""
import os
import shutil

import numpy as np
import pytest

import cosim
from cosim.diagram import Diagram
from cosim.errors import SimulationError
from cosim.fmi.block import FMU
from cosim.fmi.export import block_c_model, export_fmu
from cosim_blocks.continuous import TransferFunction
from cosim_blocks.math import Sum
from cosim_blocks.sources import Constant, Step
from tests.fmi.test_cs_compiled import steppers  # noqa: F401  (the C FMU fixture)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
DIAGRAMS = os.path.join(os.path.dirname(__file__), "..", "..", "diagrams")


def _stiff_loop(path, solver, rtol=1e-5, grid=None, **start):
    """s.x -> fast lag 1/(1e-5 s + 1) -> slow lag 1/(0.2 s + 1) -> Sum(step - slow) -> s.u:
    a mode of -1e5 1/s between the FMU's points (10 ms apart). atol 1e-10: the fast lag's
    state is its output over 1e5 (atol 1e-6 would leave its output 1e-1 free)."""
    d = Diagram("stiff loop")
    d.add(FMU("s", path=path, step=0.01, start={"k": 1.5, **start}))
    d.add(TransferFunction("fast", num=[1.0], den=[1e-5, 1.0]))
    d.add(TransferFunction("slow", num=[1.0], den=[0.2, 1.0]))
    d.add(Step("ref", step_time=0.1, initial=0.0, final=1.0))
    d.add(Sum("err", signs="+-"))
    d.add(Constant("n", value=1, dtype="int"))
    d.add(Constant("on", value=False, dtype="bool"))
    for src, dst in (("s.x", "fast.u"), ("fast.y", "slow.u"), ("ref.y", "err.u1"),
                     ("slow.y", "err.u2"), ("err.y", "s.u"), ("n.y", "s.n"), ("on.y", "s.on")):
        d.connect(src, dst)
    d.log("fast.y", "slow.y", "s.x")
    d.settings.solver, d.settings.rtol, d.settings.output_interval = solver, rtol, grid
    d.settings.atol = 1e-10
    return d


def _gap(a, b, name, period=0.01):
    """max |a - b| of signal name at the communication points (the last row at each)."""
    t = np.unique(np.round(b.time / period) * period)
    at = [np.searchsorted(r.time, t + 1e-9, side="right") - 1 for r in (a, b)]
    return np.max(np.abs(a[name][at[0]] - b[name][at[1]]))


@pytest.mark.parametrize("solver", ["auto", "Rodas3"])
@pytest.mark.parametrize("grid", [None, 0.025])
def test_rosenbrock_between_the_points_matches_radau(steppers, grid, solver):
    fast = _stiff_loop(steppers[2], solver, grid=grid).simulate(t_end=1.0)
    method = "ROS34PW2" if solver == "auto" else solver          # auto: stiff between the points
    assert fast.info["solver"] == method
    assert fast.info["between_points"] == "compiled " + method
    steps = fast.info["rhs_evaluations"] // 4                     # about 4 per step, both
    if method == "ROS34PW2":          # kept across steps and the 100 intervals
        assert fast.info["jacobian_evaluations"] < steps / 4
    else:
        assert fast.info["jacobian_evaluations"] >= 100
    ref = _stiff_loop(steppers[2], "Radau", rtol=1e-8, grid=grid).simulate(t_end=1.0)
    assert "between_points" not in ref.info
    for name in ("fast.y", "slow.y", "s.x"):
        assert _gap(fast, ref, name) < 1e-4                      # rtol 1e-5 on values near 1
    assert fast["slow.y"][-1] > 0.3
    if grid is not None:                  # rows inside the intervals: steps end at them
        np.testing.assert_allclose(fast.time, ref.time)
        for name in ("fast.y", "slow.y", "s.x"):
            np.testing.assert_allclose(fast[name], ref[name], atol=1e-4)
    rk45 = _stiff_loop(steppers[2], "RK45").simulate(t_end=1.0, force_solver=True)
    assert rk45.info["between_points"] == "compiled RK45"
    assert fast.info["rhs_evaluations"] * 5 < rk45.info["rhs_evaluations"]


@pytest.mark.parametrize("solver", ["ROS34PW2", "Rodas3"])
def test_rosenbrock_where_the_loop_cannot_run_is_radau(steppers, solver):
    d = Diagram("no FMU")
    d.add(TransferFunction("fast", num=[1.0], den=[1e-4, 1.0]))
    d.add(Step("ref", step_time=0.1, initial=0.0, final=1.0))
    d.connect("ref.y", "fast.u")
    r = d.simulate(t_end=0.5, solver=solver, output_interval=0.01)
    radau = d.simulate(t_end=0.5, solver="Radau", output_interval=0.01)
    assert r.info["solver"] == "Radau" and solver in r.info["fallback"]
    np.testing.assert_array_equal(r.data, radau.data)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("solver", ["ROS34PW2", "Rodas3"])
def test_an_interval_the_rosenbrock_method_cannot_step_is_left_to_radau(steppers, solver):
    """The FMU's output turns infinite after 0.2 s: the method hands that interval to Radau
    (ROS34PW2 after a new Jacobian did not help), and the FMU refuses the input it gives at
    0.21 s."""
    with pytest.raises(SimulationError) as info:
        _stiff_loop(steppers[2], solver, poison=0.2).simulate(t_end=1.0)
    assert "u above its limit" in str(info.value)
    partial = info.value.partial
    assert partial.info["between_points"] == "compiled " + solver
    assert partial.info["intervals_by_Radau"] == 1
    # the compiled loop's rows of that interval are not kept; Radau's steps in it (from the
    # method's last step size) may be
    assert 0.2 - 1e-9 < partial.time[-1] < 0.21


@pytest.fixture(scope="module")
def robot_cs(tmp_path_factory):
    native = cosim.load(os.path.join(DIAGRAMS, "joint_step_ff.toml"))
    return str(export_fmu(block_c_model(native.blocks["robot"], "robot"),
                          tmp_path_factory.mktemp("robot") / "robot.fmu"))


def test_the_joint_step_with_the_robot_cs_fmu_matches_lsoda_and_radau(robot_cs):
    def run(solver, rtol=1e-3, t_end=1.0):
        d = cosim.load(os.path.join(DIAGRAMS, "joint_step_ff_fmu.toml"),
                       {"robot.path": robot_cs, "robot.interface": "cs", "robot.step": 1e-3})
        d.settings.solver, d.settings.rtol = solver, rtol
        return d.simulate(t_end=t_end)

    whole = run("auto", t_end=None)                          # the file's 5 s: stiff over it
    assert whole.info["solver"] == "ROS34PW2"
    assert whole.info["between_points"] == "compiled ROS34PW2"
    assert 0 < whole.info["jacobian_evaluations"] < 5000 / 10    # kept over the 1 ms points
    rosw, rodas = run("ROS34PW2"), run("Rodas3")
    lsoda, radau = run("LSODA"), run("Radau", 1e-7)
    for j in (1, 2, 3):
        name = f"robot.qa[{j}]"
        for r in (rosw, rodas):
            assert _gap(r, radau, name, 0.005) < 1e-4            # rtol 1e-3, qa < 1 rad
            assert _gap(r, lsoda, name, 0.005) < 5e-3            # LSODA's own error
    assert rosw["robot.qa[1]"][-1] > 0.5
