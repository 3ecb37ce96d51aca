"""The robot swapped for its exported FMU (issue 4 item 4): the diagram files with
`robot` of type FMU give the native block's results, Model Exchange and Co-Simulation."""
import os
import shutil

import numpy as np
import pytest

import cosim

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DIAGRAMS = os.path.join(ROOT, "diagrams")
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


@pytest.fixture(scope="module")
def robot_fmu(joint_step_robot_fmu):
    """The plant of joint_step_ff.toml exported as `cosim export-fmu` does (FMI 2, ME + CS;
    built once a session, tests/conftest.py)."""
    return joint_step_robot_fmu


# both sides at tolerances tight enough that what differs is the model, not the solver's error
TIGHT = {"rtol": 1e-6, "atol": 1e-9}


@pytest.fixture(scope="module")
def native():
    return {name: cosim.load(os.path.join(DIAGRAMS, name)).simulate(**TIGHT)
            for name in ("joint_step_ff.toml", "trajectory_ab.toml")}


def run_fmu(fmu_name, path, interface, step=None):
    overrides = {"robot.path": path, "robot.interface": interface}
    if step is not None:
        overrides["robot.step"] = step
    diagram = cosim.load(os.path.join(DIAGRAMS, fmu_name), overrides)
    assert diagram.blocks["robot"].type_name() == "FMU"
    return diagram.simulate(**TIGHT)


def qa_error(result, reference):
    np.testing.assert_allclose(result.time, reference.time)
    assert result.columns == reference.columns
    return np.max(np.abs(result["robot.qa"] - reference["robot.qa"]))


@pytest.mark.parametrize("native_name, fmu_name", [("joint_step_ff.toml", "joint_step_ff_fmu.toml"),
                                                   ("trajectory_ab.toml", "trajectory_ab_fmu.toml")])
def test_model_exchange_fmu_matches_the_native_block(robot_fmu, native, native_name, fmu_name):
    """Our solver integrates the FMU's states: the same model, within 1e-4 rad."""
    assert qa_error(run_fmu(fmu_name, robot_fmu, "me"), native[native_name]) < 1e-4


@pytest.mark.parametrize("native_name, fmu_name, bound", [
    ("joint_step_ff.toml", "joint_step_ff_fmu.toml", 2.5e-2),
    ("trajectory_ab.toml", "trajectory_ab_fmu.toml", 5e-3)])
def test_co_simulation_fmu_at_1ms_is_one_step_of_delay_off(robot_fmu, native, native_name,
                                                          fmu_name, bound):
    """At a 1 ms communication step the sample-and-hold coupling delays torque and motor angle
    by about a step; the D gain acts on a motor whose time constant is about 1.3 ms, so the
    loop differs by up to 1.9e-2 rad in the step's transient and 4e-3 rad on the line move."""
    assert qa_error(run_fmu(fmu_name, robot_fmu, "cs", 1e-3), native[native_name]) < bound


def test_co_simulation_error_falls_with_the_communication_step(robot_fmu, native):
    """First order in the step: a quarter of the step, a quarter of the error (line move)."""
    coarse = qa_error(run_fmu("trajectory_ab_fmu.toml", robot_fmu, "cs", 1e-3),
                      native["trajectory_ab.toml"])
    fine = qa_error(run_fmu("trajectory_ab_fmu.toml", robot_fmu, "cs", 2.5e-4),
                    native["trajectory_ab.toml"])
    assert fine < coarse / 3
    assert fine < 1.5e-3


def test_fmu_diagram_names_the_missing_fmu():
    """Before `cosim export-fmu` the FMU file is missing: a clear error naming it."""
    with pytest.raises(cosim.CosimError, match="robot"):
        cosim.load(os.path.join(DIAGRAMS, "joint_step_ff_fmu.toml"),
                   {"robot.path": os.path.join(ROOT, "fmus", "build", "no_such.fmu")})


# -- the Co-Simulation master (cosim.fmi.master, issue 14) ----------------------------------
NEWTON = {"scheme": "implicit", "iteration": "newton"}


def master_error(fmu_name, path, native_result, step, coupling, t_end, **options):
    """max |qa - native qa| (rad) over [0, t_end] with the robot stepped by the master; the
    native part's solver is LSODA, which `auto` picks for the whole experiments (it would
    pick RK45 for these shorter runs: slow on the stiff reference filter)."""
    diagram = cosim.load(os.path.join(DIAGRAMS, fmu_name),
                         {"robot.path": path, "robot.interface": "cs", "robot.step": step})
    result = diagram.simulate(t_end=t_end, coupling=coupling,
                              **(TIGHT | {"solver": "LSODA"} | options))
    n = result.time.size
    np.testing.assert_allclose(result.time, native_result.time[:n])
    return float(np.max(np.abs(result["robot.qa"] - native_result["robot.qa"][:n]))), result


def test_master_explicit_scheme_is_the_sample_and_hold(robot_fmu, native):
    """Explicit, Jacobi, constant extrapolation: the master steps the robot as the sampled
    block does (the robot's outputs have no feedthrough)."""
    ref = native["joint_step_ff.toml"]
    held, _ = master_error("joint_step_ff_fmu.toml", robot_fmu, ref, 1e-3, None, 0.3)
    explicit, r = master_error("joint_step_ff_fmu.toml", robot_fmu, ref, 1e-3, "explicit", 0.3)
    assert explicit == pytest.approx(held, rel=1e-3)
    assert r.info["macro_steps"] == 300 and r.info["rollbacks"] == 0


@pytest.mark.parametrize("step, bound", [(1e-3, 1e-3), (5e-3, 1e-2)])
def test_implicit_coupling_of_the_joint_step(robot_fmu, native, step, bound):
    """Iterating each step until torque and motor angle agree, the robot FMU given the mean
    torque of the step: within 1e-3 rad at 1 ms (5.2e-4; the hold: 1.9e-2) and 1e-2 rad at
    5 ms (9.0e-3; the hold: 1.0e-1), the largest error at t = 25 ms on joint 3."""
    ref = native["joint_step_ff.toml"]
    held, _ = master_error("joint_step_ff_fmu.toml", robot_fmu, ref, step, None, 0.1)
    implicit, r = master_error("joint_step_ff_fmu.toml", robot_fmu, ref, step, NEWTON, 0.1)
    assert implicit < bound < held
    assert r.info["unconverged_steps"] == 0 and r.info["rollbacks"] > 0


def test_implicit_coupling_of_the_line_move_at_5ms_is_within_1e_3_rad(robot_fmu, native):
    ref = native["trajectory_ab.toml"]
    held, _ = master_error("trajectory_ab_fmu.toml", robot_fmu, ref, 5e-3, None, 1.5)
    implicit, _ = master_error("trajectory_ab_fmu.toml", robot_fmu, ref, 5e-3, NEWTON, 1.5)
    assert held > 1e-2 and implicit < 1e-4


@pytest.mark.parametrize("native_name, fmu_name, t_end", [
    ("joint_step_ff.toml", "joint_step_ff_fmu.toml", 0.5),
    ("trajectory_ab.toml", "trajectory_ab_fmu.toml", 2.0)])
def test_step_control_at_rtol_1e_4_chooses_its_steps_within_1e_3_rad(robot_fmu, native, native_name,
                                                                     fmu_name, t_end):
    """rtol 1e-4 for the steps and the native part's solver (LSODA; RK45's error at 1e-4 on
    the stiff reference filter is 1.3e-3 rad by itself)."""
    err, r = master_error(fmu_name, robot_fmu, native[native_name], 1e-3,
                          NEWTON | {"step_control": True, "extrapolation": "linear"}, t_end,
                          rtol=1e-4)
    assert err < 1e-3
    assert r.info["macro_steps"] != round(t_end / 1e-3)
