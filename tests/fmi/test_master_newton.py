"""Newton's start (cosim.fmi.master.MasterRun.start): each step from the outputs extrapolated
quadratically, the first pass accepted within a tenth of the tolerance (schemes.FIRST). On
the line move with the robot's CS FMU it takes about one pass a step where the held outputs
take two while the robot moves, and lands within the coupling tolerance of that solution."""
import os
import shutil

import numpy as np
import pytest

import cosim
from cosim.fmi import macro, master, schemes
from tests.fmi.test_master_pass import DIAGRAMS, robot_fmu  # noqa: F401 (the fixture)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def line_move(path):
    d = cosim.load(os.path.join(DIAGRAMS, "trajectory_ab_fmu.toml"),
                   {"robot.path": path, "robot.interface": "cs", "robot.step": 1e-3})
    return d.simulate(t_end=1.0, rtol=1e-6, atol=1e-9,
                      coupling={"scheme": "implicit", "iteration": "newton"})


def test_newton_from_the_extrapolated_start_takes_one_pass_a_step(robot_fmu,  # noqa: F811
                                                                  monkeypatch):
    r = line_move(robot_fmu)
    with monkeypatch.context() as m:                 # the held outputs, accepted at the tolerance
        m.setattr(master.MasterRun, "start", master.MasterRun.predict)
        m.setattr(schemes, "FIRST", 1.0)
        m.setattr(macro.MacroLoop, "usable", staticmethod(lambda run: False))   # Python's steps
        held = line_move(robot_fmu)
    steps = r.info["macro_steps"]
    assert steps == held.info["macro_steps"] == 1000 and r.info["unconverged_steps"] == 0
    assert r.info["coupling_iterations"] < 1.05 * steps
    assert held.info["coupling_iterations"] > 1.3 * steps
    for j in (1, 2, 3):
        np.testing.assert_allclose(r[f"robot.qa[{j}]"], held[f"robot.qa[{j}]"], rtol=0, atol=1e-6)
        assert np.max(np.abs(r[f"robot.qa[{j}]"] - held[f"robot.qa[{j}]"])) > 0
