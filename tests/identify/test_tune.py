import numpy as np
import control
import pytest

from cosim.identify import tune
from cosim_blocks.robot.identify import two_mass as tm


def three_two_mass_joints():
    """Three decoupled two-mass joints, torque (N.m) to motor angle (rad)."""
    joints = [tm.TwoMassParams(), tm.TwoMassParams(J_a=2e-3, k=4.0, d=2e-3),
              tm.TwoMassParams(J_m=1e-4, J_a=5e-4, k=3.0, d=5e-4)]
    integrator = control.tf([1.0], [1.0, 0.0])
    return control.append(*[control.tf2ss(control.ss2tf(tm.state_space(p)) * integrator) for p in joints])


def test_step_figures_of_a_known_response():
    t = np.linspace(0.0, 2.0, 2001)
    y = 1.0 + 0.5 * (t >= 0.5)
    figures = tune.step_figures(t, y, 1.0, 1.5)        # jumps from 1.0 to 1.5 at t = 0.5 s
    assert figures["overshoot"] == 0.0
    assert figures["stationary_error"] == pytest.approx(0.0)
    assert figures["iae"] == pytest.approx(0.5, abs=2e-3)
    over = tune.step_figures(t, np.where(t > 1, 1.05, 1.2), 0.0, 1.0)
    assert over["overshoot"] == pytest.approx(20.0) and over["stationary_error"] == pytest.approx(5.0)


def test_search_meets_the_requirements_where_the_start_does_not():
    plant = three_two_mass_joints()
    evaluate = tune.linear_evaluator(plant, [1.0, 0.5, 0.8], duration=4.0, filter_time=2e-3)
    start = np.array([[0.01, 0.0, 0.0005], [0.01, 0.0, 0.0005], [0.01, 0.0, 0.0]])
    requirements = tune.Requirements()
    before = evaluate(start)
    assert not tune.meets(before, requirements)
    result = tune.search(evaluate, start, requirements, max_evaluations=80)
    assert result.meets, result.figures
    assert all(row["overshoot"] <= 10.0 and row["stationary_error"] <= 10.0 for row in result.figures)
    # the figures returned are those of the returned gains
    again = evaluate(result.gains)
    for mine, theirs in zip(result.figures, again):
        assert mine["overshoot"] == pytest.approx(theirs["overshoot"])


def test_search_keeps_fixed_gains():
    plant = three_two_mass_joints()
    evaluate = tune.linear_evaluator(plant, [1.0, 0.5, 0.8], duration=2.0)
    start = np.array([[0.01, 0.0, 0.0005]] * 3)
    free = np.array([[True, False, True]] * 3)
    result = tune.search(evaluate, start, max_evaluations=30, free=free)
    assert np.all(result.gains[:, 1] == 0.0)


def test_linear_evaluator_reports_the_torque_and_the_search_respects_its_limit():
    plant = three_two_mass_joints()
    evaluate = tune.linear_evaluator(plant, [1.0, 0.5, 0.8], duration=3.0, filter_time=2e-3, samples=400)
    start = np.array([[0.01, 0.0, 0.0005], [0.01, 0.0, 0.0005], [0.01, 0.0, 0.0]])
    figures = evaluate(start)
    # with a filtered derivative the first torque is (P + D/Tf) * step
    assert figures[0]["torque_peak"] == pytest.approx((0.01 + 0.0005 / 2e-3) * 1.0, rel=1e-3)
    free = tune.search(evaluate, start, max_evaluations=80)
    limited = tune.search(evaluate, start, tune.Requirements(torque_limit=1.0), max_evaluations=150)
    assert max(row["torque_peak"] for row in free.figures) > 3.0        # unlimited, the gains grow
    assert all(row["torque_peak"] <= 1.0 for row in limited.figures), limited.figures
    assert limited.meets


def test_linear_evaluator_agrees_with_controls_closed_loop_step_response():
    from cosim.identify.linearize import pid_state_space
    plant = three_two_mass_joints()
    gains = np.array([[0.02, 0.01, 0.001], [0.03, 0.0, 0.002], [0.01, 0.02, 0.0005]])
    references = np.array([1.0, 0.5, 0.8])
    t = np.linspace(0.0, 2.0, 500)
    figures = tune.linear_evaluator(plant, references, duration=2.0, filter_time=2e-3, samples=500)(gains)
    controller = control.append(*[pid_state_space(*g, 2e-3) for g in gains])
    closed = control.feedback(plant * controller, np.eye(3))
    y = control.forced_response(closed, t, references[:, None] * np.ones((3, t.size))).outputs
    for j in range(3):
        expected = tune.step_figures(t, y[j], 0.0, references[j])
        assert figures[j]["overshoot"] == pytest.approx(expected["overshoot"], rel=1e-6, abs=1e-9)
        assert figures[j]["iae"] == pytest.approx(expected["iae"], rel=1e-6)


# -- the robot diagrams --------------------------------------------------------------------

import tomllib

TUNED = {"diagrams/joint_step_tuned.toml": "diagrams/joint_step_noff.toml",      # the seed's structure
         "diagrams/trajectory_ab_tuned.toml": "diagrams/trajectory_ab_model.toml",  # the model's feed-forward
         "diagrams/joint_move_tuned.toml": "diagrams/joint_move_model.toml"}


def _step_rows(path):
    import cosim
    from cosim import metrics
    diagram = cosim.load(path)
    result = diagram.simulate()
    out = metrics.compute(result, diagram.metrics)
    return [row for rows in out.values() if isinstance(rows, list) for row in rows]


def test_the_seed_gains_fail_the_joint_step_without_feed_forward():
    rows = _step_rows("diagrams/joint_step_noff.toml")
    assert rows[1]["stationary_error_pct"] > 100.0          # joint 2 sags under gravity (Figure 29)


@pytest.mark.parametrize("tuned", sorted(TUNED))
def test_tuned_diagrams_meet_the_seed_requirements_on_every_joint(tuned):
    rows = _step_rows(tuned)
    assert len(rows) == 3
    for row in rows:
        assert row["overshoot_pct"] <= 10.0, rows
        assert row["stationary_error_pct"] <= 10.0, rows


@pytest.mark.parametrize("tuned", sorted(TUNED))
def test_tuned_diagrams_differ_from_their_sources_only_in_the_gains(tuned):
    with open(tuned, "rb") as fh:
        mine = tomllib.load(fh)
    with open(TUNED[tuned], "rb") as fh:
        source = tomllib.load(fh)
    for name in ("P", "I", "D"):
        mine["blocks"]["controller"].pop(name)
        source["blocks"]["controller"].pop(name)
    assert mine.pop("name") == source.pop("name") + ", tuned gains"
    assert mine == source


def test_tuned_gains_are_the_same_in_both_diagrams_and_stable_with_margins_on_the_linearization():
    # robustness itself is checked on the nonlinear plant over the scenario set (tests/sweeps/test_workspace.py)
    import cosim
    from cosim.identify.linearize import closed_loop_poles, joint_margins
    from cosim_blocks.robot.linear import linearize_robot_block
    gains = [tune.diagram_gains(cosim.load(path), "controller") for path in sorted(TUNED)]
    for other in gains[1:]:
        np.testing.assert_array_equal(gains[0], other)
    for path in sorted(TUNED):
        diagram = cosim.load(path)
        plant = linearize_robot_block(diagram.blocks["robot"])
        assert np.all(closed_loop_poles(plant, gains[0], 0.01).real < 0)
        for row in joint_margins(plant, gains[0], 0.01):
            assert row["phase_margin"] >= 35.0 and row["stability_margin"] >= 0.4, row


def test_write_tuned_round_trip(tmp_path):
    import cosim
    gains = np.array([[2.0, 0.1, 0.2], [3.0, 0.2, 0.3], [4.0, 0.3, 0.01]])
    target = tmp_path / "tuned.toml"
    tune.write_tuned("diagrams/joint_step_noff.toml", target, "controller", gains, note="a note")
    assert target.read_text().startswith("# Tuned by `cosim tune`")
    np.testing.assert_allclose(tune.diagram_gains(cosim.load(target), "controller"), gains)


def test_unknown_block_is_a_clear_error():
    import cosim
    from cosim.errors import DiagramError
    with pytest.raises(DiagramError, match="no such block"):
        tune.diagram_gains(cosim.load("diagrams/joint_step_noff.toml"), "pid")


def test_tune_command_runs_a_short_search_and_writes_the_diagram(tmp_path, capsys):
    from cosim.cli import main
    out = tmp_path / "short.toml"
    code = main(["tune", "diagrams/joint_step_noff.toml", "--block", "controller", "--overshoot", "10",
                 "--stationary-error", "10", "--evaluations", "4", "--out", str(out)])
    text = capsys.readouterr().out
    assert code in (0, 1)
    assert "joint_step_noff joints joint 2: overshoot" in text and "controller.P = [" in text
    assert "] N.m/rad" in text and "] N.m.s/rad" in text
    assert out.exists()


SCENARIOS = """
[factors.spring]
cases = [{}, { "plant.A" = [[0.0, 1.0], [-4.0, -0.5]] }, { "plant.A" = [[0.0, 1.0], [-1.0, -0.2]] }]
"""


def test_tune_over_scenarios_meets_the_limits_on_every_scenario(tmp_path):
    from cosim.sweeps import sweep
    spec = tmp_path / "springs.toml"
    spec.write_text(SCENARIOS)
    params = ["pid.kp", "pid.ki", "pid.kd"]
    requirements = tune.Requirements(overshoot=10.0, stationary_error=5.0, aim=0.8)
    result = tune.tune_diagram("tests/sweeps/msd.toml", params, requirements, max_evaluations=40,
                               scenarios=spec, scheduler="sync", step=0.5, start=[[40.0, 20.0, 2.0]],
                               log=lambda text: None)
    assert result.meets, result.figures
    # the figures are the worst over the scenarios: check against a sweep of those values
    fixed = tune.value_overrides(params, result.gains)
    rows = sweep("tests/sweeps/msd.toml", cases=str(spec), scheduler="sync", progress=False).rows
    assert len(rows) == 3
    again = sweep("tests/sweeps/msd.toml", runs=[dict(r["params"], **fixed) for r in rows], scheduler="sync",
                  progress=False).rows
    worst = max(r["joints.overshoot_pct[1]"] for r in again)
    assert result.figures[0]["overshoot"] == pytest.approx(worst)
    assert worst <= 10.0 < max(r["joints.overshoot_pct[1]"] for r in rows)     # the start did not meet it
    assert result.figures[0]["worst_at"] in [r["params"] for r in rows]


def test_tune_writes_any_top_level_parameter(tmp_path):
    import cosim
    target = tmp_path / "msd_tuned.toml"
    tune.write_tuned("tests/sweeps/msd.toml", target, ["pid.kp", "pid.kd"], [[12.5, 3.25]])
    diagram = cosim.load(target)
    assert diagram.blocks["pid"].param_values["kp"] == 12.5 and diagram.blocks["pid"].param_values["kd"] == 3.25
    with pytest.raises(cosim.CosimError, match="top-level"):
        tune.write_tuned("tests/sweeps/msd.toml", target, ["pid.kp[1]"], [[1.0]])


def test_tune_and_sweep_draw_progress_only_when_asked_or_on_a_terminal(capsys):
    from cosim.sweeps import sweep
    kwargs = dict(max_evaluations=3, scheduler="sync", log=lambda text: None)
    tune.tune_diagram("tests/sweeps/msd.toml", ["pid.kp"], progress=True, **kwargs)
    assert "round/s" in capsys.readouterr().err
    tune.tune_diagram("tests/sweeps/msd.toml", ["pid.kp"], **kwargs)           # stderr is no terminal here
    sweep("tests/sweeps/msd.toml", grid={"pid.kp": [10.0, 20.0]}, scheduler="sync")
    assert capsys.readouterr().err == ""
    sweep("tests/sweeps/msd.toml", grid={"pid.kp": [10.0, 20.0]}, scheduler="sync", progress=True)
    assert "sweep: " in capsys.readouterr().err


def test_tune_command_with_parameters_and_scenarios(tmp_path, capsys):
    from cosim.cli import main
    spec = tmp_path / "springs.toml"
    spec.write_text(SCENARIOS)
    out = tmp_path / "msd_tuned.toml"
    code = main(["tune", "tests/sweeps/msd.toml", "--param", "pid.kp", "--param", "pid.kd", "--scenarios", str(spec),
                 "--evaluations", "3", "--out", str(out)])
    text = capsys.readouterr().out
    assert code in (0, 1) and "on every scenario" in text and "pid.kp = [" in text
    assert "msd joints joint 1: overshoot" in text and "(worst at " in text
    assert out.read_text().startswith("# Tuned by `cosim tune` from ")
