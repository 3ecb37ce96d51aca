"""The tuned diagrams meet the seed's requirements (overshoot and stationary error at most 10 %)
on every scenario of diagrams/scenarios/workspace.toml: steps and line moves over the workspace in
both directions, small and large, with mass errors of +-25 % per link in plant and model."""
import pytest

import cosim

SCENARIOS = "diagrams/scenarios/workspace.toml"


@pytest.mark.parametrize("diagram, runs", [("diagrams/joint_step_tuned.toml", 8 * 15),
                                           ("diagrams/trajectory_ab_tuned.toml", 7 * 15)])
def test_the_tuned_diagram_meets_10_percent_on_every_scenario(diagram, runs):
    result = cosim.sweep(diagram, cases=SCENARIOS, scheduler="sync", progress=False)
    assert len(result.rows) == runs and not result.failed, result.summary()
    for row in result.rows:
        for j in (1, 2, 3):
            assert row[f"joints.overshoot_pct[{j}]"] <= 10.0, (j, row["params"])
            assert row[f"joints.stationary_error_pct[{j}]"] <= 10.0, (j, row["params"])
