"""The HIL block in a diagram, against the real emulator process."""

import math
import threading

import numpy as np
import pytest

from cosim_blocks.sources import Constant, Step
from cosim.diagram import Diagram
from cosim.errors import CosimError, ParameterError, SimulationError
from cosim.hil.block import HIL
from cosim_blocks.robot.axes import NI_AXES_MAP

from cosim_blocks.robot.axes.process import free_port


def diagram(port, source, rate=50.0, **hil):
    d = Diagram("hil test")
    d.add(source)
    d.add(HIL("hil", map=NI_AXES_MAP, port=port, rate=rate, **hil))
    d.connect(f"{source.name}.y", "hil.qm_ref")
    d.log("hil.qm", "hil.qmd", "hil.period", "hil.late", f"{source.name}.y")
    return d


def rest_qm():
    """Motor angles of the robot at rest at qa = 0 (the emulator's start)."""
    from cosim_blocks.robot.dynamics import equilibrium
    from cosim_blocks.robot.parameters import load_parameters

    x0 = np.zeros(12)
    equilibrium(np.zeros(3), load_parameters().vector, x0)
    return x0[6:9]


def test_a_sequence_of_setpoints_drives_the_measured_angles(emulator):
    emu = emulator
    q0 = rest_qm()
    step1 = q0 + np.radians([10.0, 6.0, -8.0])
    step2 = q0 + np.radians([-5.0, 12.0, 4.0])
    source = Step("ref", step_time=0.6, initial=step1.tolist(), final=step2.tolist(),
                  unit="rad")
    result = diagram(emu.port, source).simulate(t_end=1.6)
    t = result.time
    qm = np.column_stack([result[f"hil.qm[{i}]"] for i in (1, 2, 3)])
    at = np.searchsorted(t, 0.58)
    assert np.degrees(np.abs(qm[at] - step1)).max() < 1.0
    assert np.degrees(np.abs(qm[-1] - step2)).max() < 1.0
    # the measured motor speed never exceeds the profile's 120 deg/s (60 of the joint) by much
    qmd = np.column_stack([result[f"hil.qmd[{i}]"] for i in (1, 2, 3)])
    assert np.degrees(np.abs(qmd)).max() < 180.0
    period = result["hil.period"][2:]
    assert np.median(period) == pytest.approx(0.02, rel=0.2)
    assert result["hil.late"][-1] >= 0
    assert "enable" in emu.log() and "reset" in emu.log()


def before_exchange(block, at_call, action):
    """Run `action()` just before the block's `at_call`-th update."""
    original = block.update
    calls = {"n": 0}

    def update(t, x, d, u):
        calls["n"] += 1
        if calls["n"] == at_call:
            action()
        return original(t, x, d, u)

    block.update = update


def stalling(block, at_call, seconds):
    """Make the host hang for `seconds` before its `at_call`-th exchange."""
    before_exchange(block, at_call, lambda: threading.Event().wait(seconds))


def test_killing_the_emulator_mid_run_keeps_the_data_and_ends_clearly(start_emulator):
    emu = start_emulator()
    source = Constant("ref", value=rest_qm().tolist(), unit="rad")
    d = diagram(emu.port, source, timeout=0.3)
    before_exchange(d.blocks["hil"], 26, emu.kill)   # at t = 0.5 s
    with pytest.raises(SimulationError) as err:
        d.simulate(t_end=5.0)
    message = str(err.value)
    assert "block 'hil'" in message and f"127.0.0.1:{emu.port}" in message
    assert "lost the axes at t = 0.5 s" in message and "\n" not in message
    partial = err.value.partial
    assert partial is not None and partial.time[-1] == pytest.approx(0.48)
    assert partial.time.size == 25 and np.all(np.isfinite(partial["hil.qm[2]"]))


def test_the_watchdog_trips_when_the_host_stalls(start_emulator):
    emu = start_emulator("--watchdog-s", "0.3")
    source = Constant("ref", value=rest_qm().tolist(), unit="rad")
    block = HIL("hil", map=NI_AXES_MAP, port=emu.port, rate=50.0)
    d = Diagram("stall")
    d.add(source)
    d.add(block)
    d.connect("ref.y", "hil.qm_ref")
    stalling(block, 10, 0.8)  # the host hangs for longer than the watchdog allows
    with pytest.raises(SimulationError, match="watchdog has tripped") as err:
        d.simulate(t_end=3.0)
    assert "t = 0.18 s" in str(err.value)  # the 10th hit at 50 Hz
    assert "watchdog tripped" in emu.log()


def test_a_setpoint_out_of_range_is_refused_and_stops_the_run(emulator):
    refused = emulator.log().count("refused write")
    source = Constant("ref", value=[0.0, math.radians(-70.0), 0.0], unit="rad")
    with pytest.raises(SimulationError, match=r"refused set-point .*illegal data value"):
        # the safe start off (it would refuse this far set-point first): the axes refuse it
        diagram(emulator.port, source, start_tolerance=math.inf).simulate(t_end=1.0)
    assert emulator.log().count("refused write") == refused + 1


class NaNSource(Constant):
    """Zeros whose second element is NaN: parameters refuse NaN, a signal may still become one."""

    def setup(self):
        super().setup()
        self.y = np.array([0.0, np.nan, 0.0])


def test_a_non_finite_setpoint_never_leaves_the_host(emulator):
    refused = emulator.log().count("refused write")
    source = NaNSource("ref", value=[0.0, 0.0, 0.0], unit="rad")
    with pytest.raises(SimulationError, match="not finite"):
        diagram(emulator.port, source).simulate(t_end=1.0)
    assert emulator.log().count("refused write") == refused


def test_no_emulator_gives_a_clear_start_error():
    port = free_port()
    source = Constant("ref", value=[0.0, 0.0, 0.0], unit="rad")
    with pytest.raises(CosimError, match=f"{port}.*cannot reach the axes: cannot connect"):
        diagram(port, source, timeout=0.3).simulate(t_end=1.0)


@pytest.mark.parametrize("values, match", [
    ({"rate": 0.0}, "'rate'"),
    ({"timeout": 0.0}, "'timeout'"),
    ({"port": 70000}, "'port'"),
    ({"reconnect": -1}, "'reconnect'"),
])
def test_bad_parameters_are_named(values, match):
    with pytest.raises(ParameterError, match=match):
        HIL("hil", map=NI_AXES_MAP, **values)


def test_a_slow_host_records_late_hits_and_long_periods(emulator):
    source = Constant("ref", value=rest_qm().tolist(), unit="rad")
    # the shared emulator stands where an earlier test left it: no safe-start check here
    d = diagram(emulator.port, source, rate=50.0, start_tolerance=math.inf)
    stalling(d.blocks["hil"], 10, 0.1)
    result = d.simulate(t_end=0.8)
    assert result["hil.late"][-1] >= 1
    assert result["hil.period"].max() >= 0.1
    timing = d.blocks["hil"].timing()
    # 41 hits in 0.8 s; the first is the warm-up, so 40 exchanges and 39 periods
    assert timing["count"] == 39 and timing["max"] >= 0.1 and timing["late"] >= 1


def test_a_frozen_emulator_gives_a_timeout_error(start_emulator):
    import os
    import signal

    emu = start_emulator()
    source = Constant("ref", value=rest_qm().tolist(), unit="rad")
    d = diagram(emu.port, source, timeout=0.3)
    before_exchange(d.blocks["hil"], 26, lambda: os.kill(emu.process.pid, signal.SIGSTOP))
    try:
        with pytest.raises(SimulationError, match=r"t = 0.5 s: no answer to a set-point write "
                                                  r"within 0.3 s"):
            d.simulate(t_end=5.0)
    finally:
        os.kill(emu.process.pid, signal.SIGCONT)
