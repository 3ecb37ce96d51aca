"""Random workspace scenarios (cosim_blocks.robot.scenarios): drawn again from their seed, within the
joint limits, every sign combination, small and large steps, line moves whose joints move one way."""
import itertools

import numpy as np
import pytest

from cosim.sweeps import space
from cosim_blocks.robot import scenarios
from cosim_blocks.robot.kinematics import JOINT_LIMITS, forward_kinematics
from cosim_blocks.robot.trajectory import line_move

SPEC = "diagrams/scenarios/sampling.toml"


@pytest.fixture(scope="module")
def drawn():
    return scenarios.draw(scenarios.read_spec(SPEC), 300, 20, seed=5)


def test_a_set_is_drawn_again_from_its_seed_and_another_seed_draws_another(drawn):
    spec = scenarios.read_spec(SPEC)
    assert scenarios.draw(spec, 300, 20, seed=5) == drawn
    other = scenarios.draw(spec, 300, 0, seed=6)
    assert not set(map(str, other["factors"]["joint_step"]["cases"])) & set(map(str, drawn["factors"]["joint_step"]["cases"]))


def test_joint_steps_cover_the_joint_ranges_in_every_direction_small_and_large(drawn):
    cases = drawn["factors"]["joint_step"]["cases"]
    start = np.array([c["planner.initial"] for c in cases])
    target = np.array([c["planner.final"] for c in cases])
    assert np.all(start == np.array([c["robot.qa0"] for c in cases]))
    assert np.all(start == np.array([c["refgen.qa_ref0"] for c in cases]))
    for q in (start, target):
        assert np.all(q >= JOINT_LIMITS[:, 0] - 1e-6) and np.all(q <= JOINT_LIMITS[:, 1] + 1e-6)
    step = np.rad2deg(target - start)
    assert np.all(np.abs(step) >= 2.0 - 1e-4)
    signs = {tuple(s) for s in np.sign(step).astype(int)}
    assert signs == set(itertools.product((-1, 1), repeat=3))
    largest = np.abs(step).max(axis=1)
    assert np.mean(largest <= 20.0 + 1e-9) > 0.2 and np.mean(largest >= 100.0) > 0.3     # small and large
    for j, (lo, hi) in enumerate(np.rad2deg(JOINT_LIMITS)):     # the starts spread over each range
        assert start[:, j].min() < np.deg2rad(lo + 0.1 * (hi - lo)) and start[:, j].max() > np.deg2rad(hi - 0.1 * (hi - lo))


def test_masses_err_by_up_to_25_percent_per_link_apart_in_plant_and_model(drawn):
    cases = drawn["factors"]["joint_step"]["cases"] + drawn["factors"]["line_move"]["cases"]
    plant = np.array([[c["robot.scales"][m] for m in ("m1", "m2", "m3")] for c in cases])
    model = np.array([[c["controller.scales"][m] for m in ("m1", "m2", "m3")] for c in cases])
    assert all(c["refgen.scales"] == c["controller.scales"] for c in cases)
    for f in (plant, model):
        assert f.min() >= 0.75 and f.max() <= 1.25 and f.min() < 0.76 and f.max() > 1.24
    assert abs(np.corrcoef(plant.ravel(), model.ravel())[0, 1]) < 0.2


def test_line_moves_are_reachable_and_every_joint_moves_one_way(drawn):
    cases = drawn["factors"]["line_move"]["cases"]
    assert len(cases) == 20
    for c in cases:
        plan = line_move(c["planner.q0"], c["planner.B"], c["planner.speed"], n=200)
        net = plan.q[-1] - plan.q[0]
        assert np.all(np.abs(np.rad2deg(net)) >= 5.0)
        progress = (plan.q - plan.q[0]) / net
        assert progress.max() <= 1.01 + 1e-9 and progress.min() >= -0.01 - 1e-9
        length = np.linalg.norm(np.asarray(c["planner.B"]) - forward_kinematics(c["planner.q0"]))
        assert length / c["planner.speed"] == pytest.approx(3.0, rel=1e-4)


def test_the_command_writes_a_sweep_specification_whose_factors_apply_per_diagram(tmp_path):
    from cosim.cli import main
    out = tmp_path / "s.toml"
    assert main(["scenarios", SPEC, "--joint-steps", "7", "--line-moves", "3", "--seed", "2",
                 "--out", str(out)]) == 0
    assert len(space.cases(out, "diagrams/joint_step_tuned.toml")) == 7
    assert len(space.cases(out, "diagrams/trajectory_ab_tuned.toml")) == 3
    drawn = scenarios.draw(scenarios.read_spec(SPEC), 7, 3, seed=2)
    steps = space.cases(out, "joint_step_x.toml")
    assert steps == drawn["factors"]["joint_step"]["cases"]
    moves = space.cases(out, "diagrams/joint_move_tuned.toml")        # the same steps as joint moves
    assert [(m["planner.q0"], m["planner.q_target"], m["robot.scales"]) for m in moves] == \
        [(s["planner.initial"], s["planner.final"], s["robot.scales"]) for s in steps]


def test_the_shipped_training_and_validation_sets_are_drawn_again_from_their_seeds_and_share_no_case():
    spec = scenarios.read_spec(SPEC)
    training = scenarios.draw(spec, 100, 30, seed=1)["factors"]
    validation = scenarios.draw(spec, 500, 0, seed=2)["factors"]
    for name, diagram in (("joint_step", "joint_step_x.toml"), ("line_move", "trajectory_ab_x.toml")):
        assert space.cases("diagrams/scenarios/training.toml", diagram) == training[name]["cases"]
    shipped = space.cases("diagrams/scenarios/validation.toml", "joint_step_x.toml")
    assert shipped == validation["joint_step"]["cases"]
    moves = space.cases("diagrams/scenarios/validation.toml", "trajectory_ab_x.toml")
    assert len(shipped) == 500 and len(moves) == 200
    seen = {str(c) for f in training.values() for c in f["cases"]}
    assert not seen & {str(c) for c in shipped + moves}


def test_a_bad_specification_is_one_line_naming_the_file(tmp_path, capsys):
    from cosim.cli import main
    bad = tmp_path / "bad.toml"
    bad.write_text(open(SPEC).read().replace('small_size = "uniform(2, 20)"', 'small_size = "uniform(20)"')
                   .replace("[line_move]", "[no_line_move]"))
    for spec, message in ((tmp_path / "none.toml", "sampling specification not found"),
                          (bad, "uniform() takes two numbers")):
        assert main(["scenarios", str(spec), "--joint-steps", "3", "--line-moves", "0", "--out",
                     str(tmp_path / "s.toml")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and str(spec) in err and message in err and err.count("\n") == 1
    assert main(["scenarios", str(bad), "--joint-steps", "0", "--line-moves", "2", "--out", str(tmp_path / "s.toml")]) == 2
    assert "lacks 'line_move'" in capsys.readouterr().err


def test_a_specification_that_is_a_fifo_is_refused(tmp_path):
    """It was read with open(): a FIFO waited for ever."""
    import os
    os.mkfifo(tmp_path / "spec.toml")
    from cosim.errors import CosimError
    with pytest.raises(CosimError, match="the sampling specification is not a regular file"):
        scenarios.read_spec(tmp_path / "spec.toml")
