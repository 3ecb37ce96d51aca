"""A fresh validation sample on every run: joint steps and line moves drawn with a new seed (printed on
failure, to draw them again with `cosim scenarios diagrams/scenarios/sampling.toml --seed N`) and run on
the shipped tuned diagrams. Every line move and every joint move (the model's feed-forward) meets the seed's
10 % limits; of the joint steps, the share that does must not fall below 3 standard deviations under the
validation sample's (docs/guide/identification.md)."""
import secrets

import numpy as np

from cosim.identify import tune, validate
from cosim_blocks.robot import scenarios

SPEC = "diagrams/scenarios/sampling.toml"
DIAGRAMS = ["diagrams/joint_step_tuned.toml", "diagrams/trajectory_ab_tuned.toml"]
JOINT_MOVES = "diagrams/joint_move_tuned.toml"
JOINT_STEPS, LINE_MOVES, JOINT_MOVE_COUNT = 40, 12, 8
JOINT_STEP_SHARE = 0.54          # of the 500 joint steps of diagrams/scenarios/validation.toml


def test_a_fresh_sample_meets_the_limits_as_the_validation_did(tmp_path):
    seed = secrets.randbelow(10**6) + 100          # 1 and 2 drew the training and validation sets
    path = tmp_path / "fresh.toml"
    scenarios.write(path, scenarios.draw(scenarios.read_spec(SPEC), JOINT_STEPS, LINE_MOVES, seed), SPEC)
    params = tune.gain_paths("controller")
    import cosim
    values = tune.parameter_values(cosim.load(DIAGRAMS[0]), params)
    steps, lines = validate.validate(DIAGRAMS, params, values, path, tune.Requirements())
    assert steps["runs"] == JOINT_STEPS and lines["runs"] == LINE_MOVES
    assert lines["meeting"] == LINE_MOVES, (seed, validate.report_text([lines], tune.Requirements()))
    low = JOINT_STEP_SHARE - 3 * np.sqrt(JOINT_STEP_SHARE * (1 - JOINT_STEP_SHARE) / JOINT_STEPS)
    assert steps["meeting"] >= low * JOINT_STEPS, (seed, validate.report_text([steps], tune.Requirements()))
    moves_path = tmp_path / "moves.toml"         # other starts and targets, as joint moves
    scenarios.write(moves_path, scenarios.draw(scenarios.read_spec(SPEC), JOINT_MOVE_COUNT, 0, seed + 1), SPEC)
    [moves] = validate.validate([JOINT_MOVES], params, values, moves_path, tune.Requirements())
    assert moves["runs"] == moves["meeting"] == JOINT_MOVE_COUNT, (seed, validate.report_text([moves], tune.Requirements()))
