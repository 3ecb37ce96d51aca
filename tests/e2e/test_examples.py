"""The README's example diagrams: a continuous and a sampled PID on a mass-spring-damper."""
import os

import numpy as np
import pytest

import cosim

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                        "diagrams", "examples")


@pytest.mark.parametrize("name", ["msd_pid.toml", "msd_discrete_pid.toml"])
def test_pid_brings_the_mass_to_the_reference(name):
    result = cosim.load(os.path.join(EXAMPLES, name)).simulate()
    assert result["plant.y"][-1] == pytest.approx(0.01, abs=2e-5)      # integral action
    assert result["plant.y"][result.time < 0.5].max() == 0.0            # nothing before the step


def test_sampled_controller_holds_its_output_between_samples():
    result = cosim.load(os.path.join(EXAMPLES, "msd_discrete_pid.toml")).simulate()
    u, t = result["pid.y"], result.time
    inside = (t > 0.5) & (np.mod(t + 1e-9, 0.01) > 2e-3)              # grid points between hits
    hits = np.floor((t + 1e-9) / 0.01)
    for k in np.unique(hits[inside])[:50]:
        same = u[inside & (hits == k)]
        assert np.ptp(same) == 0.0
