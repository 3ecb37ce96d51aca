"""Gain tables tuned per grid point (cosim_blocks.robot.schedule_tuning): cases by nearest target,
a real search per point on a real diagram, the table written into a diagram that loads and
schedules those gains."""
import numpy as np

import cosim
from cosim.identify import tune
from cosim_blocks.robot import schedule_tuning
from cosim_blocks.robot.controller import _gains

SOURCE = "diagrams/joint_step_tuned.toml"


def _case(q2, q3, final2=None):
    start = [0.3, q2 - 0.05, q3 + 0.05]
    final = [0.35, q2 if final2 is None else final2, q3]
    return {"planner.initial": start, "robot.qa0": start, "refgen.qa_ref0": start, "controller.qa_ref0": start,
            "planner.final": final}


def test_cases_go_to_the_grid_point_nearest_their_target_in_grid_spacings():
    q2, q3 = [0.0, 1.0, 2.0], [-1.0, 1.0]
    cases = [_case(0.1, -0.9), _case(0.9, 0.2), _case(1.6, 0.9), _case(1.4, -0.1)]
    groups = schedule_tuning.partition(cases, q2, q3)
    assert sorted(groups) == [(i, k) for i in range(3) for k in range(2)]
    assert groups[(0, 0)] == [cases[0]] and groups[(1, 1)] == [cases[1]] and groups[(2, 1)] == [cases[2]]
    assert groups[(1, 0)] == [cases[3]]          # 0.4 spacings along q2, 0.55 along q3 (spacing 2)
    assert groups[(0, 1)] == groups[(2, 0)] == []
    single = schedule_tuning.partition(cases, [1.0], [0.0])
    assert single[(0, 0)] == cases


def test_a_table_tuned_per_point_is_written_and_scheduled(tmp_path):
    start = tune.diagram_gains(cosim.load(SOURCE), "controller")
    q2, q3 = [0.2, 1.6], [0.0]
    lines = []
    table = schedule_tuning.tune_table(SOURCE, start, [_case(0.3, 0.1)], q2, q3, evaluations=2, log=lines.append)
    assert table.shape == (2, 1, 3, 3)
    np.testing.assert_array_equal(table[1, 0], start.T)          # no case near q2 = 1.6: the start
    assert not np.array_equal(table[0, 0], start.T) and np.all(table[0, 0] > 0)    # searched
    assert "1 cases, worst figure" in lines[0] and "no case" in lines[1]
    target = tmp_path / "scheduled.toml"
    schedule_tuning.write_scheduled(SOURCE, target, q2, q3, table, note="a test")
    diagram = cosim.load(target)
    c = diagram.blocks["controller"]
    assert diagram.name.endswith(", scheduled gains")
    for i, q in enumerate(q2):
        g, dg = np.empty(9), np.empty((9, 2))
        _gains(np.array([0.0, q, 0.0, 0, 0, 0, 0, 0, 0]), c.p, g, dg)
        np.testing.assert_allclose(g, np.round(table[i, 0], 6).ravel(), rtol=1e-12)


def test_the_shipped_schedule_is_stable_with_margins_at_every_grid_point():
    from cosim.identify.linearize import closed_loop_poles, joint_margins
    from cosim_blocks.robot.linear import linearize_robot_block
    path = "diagrams/joint_step_scheduled.toml"
    c = cosim.load(path).blocks["controller"]
    table = np.asarray(c.gain_table)
    assert table.shape == (len(c.schedule_q2), len(c.schedule_q3), 3, 3) and np.all(table > 0)
    for i, a in enumerate(c.schedule_q2):
        for k, b in enumerate(c.schedule_q3):
            plant = linearize_robot_block(cosim.load(path, {"robot.qa0": [0.0, a, b]}).blocks["robot"])
            gains = table[i, k].T                      # rows joints, columns P, I, D
            assert np.all(closed_loop_poles(plant, gains, 0.01).real < 0)
            for row in joint_margins(plant, gains, 0.01):
                assert row["phase_margin"] >= 35.0 and row["stability_margin"] >= 0.4, (a, b, row)
