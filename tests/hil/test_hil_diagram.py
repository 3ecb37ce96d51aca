"""diagrams/trajectory_ab_hil.toml against the emulator process: the line move over HIL."""
import os

import numpy as np
import pytest

import cosim
from cosim.errors import SimulationError
from cosim.metrics import compute

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DIAGRAM = os.path.join(ROOT, "diagrams", "trajectory_ab_hil.toml")
QA0 = ["-0.5880026035475676", "1.0451619938204273", "-2.259608873487382"]


def test_line_move_over_hil_reaches_b(start_emulator):
    emu = start_emulator("--qa0", *QA0)
    diagram = cosim.load(DIAGRAM, {"hil.port": emu.port})
    result = diagram.simulate()
    metrics = compute(result, diagram.metrics)
    np.testing.assert_allclose(result["fk.p"][-1], [0.25, 0.15, 0.40], atol=2e-3)
    assert metrics["path"]["max_error_m"] < 0.02
    # soft real time at 100 Hz: the measured periods are there, most of them on time
    period = result["hil.period"]
    assert np.median(period[period > 0]) == pytest.approx(0.01, rel=0.2)


def test_killed_axes_end_the_run_with_the_data_so_far(start_emulator):
    emu = start_emulator("--qa0", *QA0)
    diagram = cosim.load(DIAGRAM, {"hil.port": emu.port, "hil.timeout": 0.3})
    killer = diagram.blocks["hil"]
    original = killer.update
    calls = {"n": 0}

    def update(t, x, d, u):
        calls["n"] += 1
        if calls["n"] == 50:
            emu.kill()
        return original(t, x, d, u)

    killer.update = update
    with pytest.raises(SimulationError) as info:
        diagram.simulate()
    partial = info.value.partial
    assert partial is not None and 0.3 < partial.time[-1] < 4.5
    assert "hil" in str(info.value)
