"""The HIL block against the emulator process: the safe start, resynchronizing after a
stall (never a burst), failing beyond max_stall, and reconnecting to a restarted emulator."""
import re
import threading

import numpy as np
import pytest

from cosim_blocks.sources import Constant
from cosim.errors import SimulationError

from .test_hil_block import before_exchange, diagram, rest_qm, stalling


def test_a_far_first_setpoint_is_refused_before_the_axes_are_enabled(start_emulator):
    emu = start_emulator()
    far = rest_qm() + [0.0, 0.5, 0.0]
    with pytest.raises(SimulationError) as err:
        diagram(emu.port, Constant("ref", value=far.tolist(), unit="rad")).simulate(t_end=1.0)
    message = str(err.value)
    assert "will not enable at t = 0 s: the set-point qm_ref[2]" in message
    assert "is 0.5 rad from the measured qm[2]" in message and "(start_tolerance 0.2 rad)" in message
    assert "joint move from the measured qm = [" in message and "\n" not in message
    assert err.value.partial is not None
    assert "enable:" not in emu.log()                         # the brakes never came off


def test_a_near_first_setpoint_within_a_set_tolerance_starts(start_emulator):
    emu = start_emulator()
    near = rest_qm() + [0.0, 0.3, 0.0]
    result = diagram(emu.port, Constant("ref", value=near.tolist(), unit="rad"),
                     start_tolerance=0.35).simulate(t_end=0.5)
    assert result["hil.qm[2]"][-1] > rest_qm()[1] + 0.2          # on its way at 120 deg/s of motor
    assert "enable:" in emu.log()


def test_after_a_stall_the_block_skips_the_missed_periods_and_never_bursts(start_emulator):
    emu = start_emulator("--watchdog-s", "5")
    d = diagram(emu.port, Constant("ref", value=rest_qm().tolist(), unit="rad"), rate=50.0)
    d.log("hil.missed")
    stalling(d.blocks["hil"], 10, 0.3)           # the host hangs 0.3 s = 15 periods before hit 10
    result = d.simulate(t_end=1.2)
    missed = result["hil.missed"]
    assert missed[-1] >= 14 and missed[0] == 0
    periods = np.asarray(d.blocks["hil"].periods)
    stall = int(np.argmax(periods))
    assert periods[stall] >= 0.3
    after = periods[stall + 1:]
    # paced at 20 ms again: the 15 missed set-points are not sent back to back (that burst
    # would take about 1 ms each); one late exchange may still be caught up within a period
    assert after.size >= 20 and after[:10].sum() > 0.7 * 10 * 0.02
    assert np.sum(after < 0.005) <= 1
    assert np.median(after) == pytest.approx(0.02, rel=0.2)


def test_a_stall_beyond_max_stall_stops_the_axes_and_fails(start_emulator):
    emu = start_emulator("--watchdog-s", "5")
    d = diagram(emu.port, Constant("ref", value=rest_qm().tolist(), unit="rad"), rate=50.0, max_stall=0.5)
    stalling(d.blocks["hil"], 10, 1.0)
    with pytest.raises(SimulationError) as err:
        d.simulate(t_end=3.0)
    message = str(err.value)
    assert re.search(r"the host stalled (0\.9|1\.)\d* s", message) and "at t = 0.18 s (max_stall 0.5 s); the axes stopped" in message
    assert "stop: axes hold" in emu.log()
    assert err.value.partial.time[-1] == pytest.approx(0.16)


def test_reconnect_reaches_a_restarted_emulator_and_the_run_goes_on(start_emulator):
    emu = start_emulator()
    d = diagram(emu.port, Constant("ref", value=rest_qm().tolist(), unit="rad"), timeout=0.3,
                reconnect=50, reconnect_delay=0.2)
    d.log("hil.missed")
    restarted = []

    def kill_and_restart():
        emu.kill()
        threading.Timer(0.5, lambda: restarted.append(start_emulator(port=emu.port))).start()

    before_exchange(d.blocks["hil"], 26, kill_and_restart)       # at t = 0.5 s
    result = d.simulate(t_end=1.5)
    assert restarted and "enable:" in restarted[0].log()        # started, reset and enabled again
    assert result.time[-1] == pytest.approx(1.5)
    assert result["hil.missed"][-1] >= 5                        # the time lost shows in the result
    qm = np.column_stack([result[f"hil.qm[{i}]"] for i in (1, 2, 3)])
    assert np.degrees(np.abs(qm[-1] - rest_qm())).max() < 1.0
