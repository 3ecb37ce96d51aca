"""Live sessions (generic): soft real time, parameter changes while running, the recording."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import cosim
from cosim.errors import ParameterError
from cosim.live import LiveSession
from cosim.result import Result

MSD = "diagrams/examples/msd_pid.toml"


def wait_for(condition, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_runs_paced_to_the_wall_clock_and_records_every_sample(tmp_path):
    record = tmp_path / "live.csv"
    session = LiveSession(cosim.load(MSD), ["ref.y", "plant.y", "pid.y"], rate=50.0,
                          record=record)
    session.start()
    wait_for(lambda: session.seq >= 5)           # compiled and running
    seq0, wall0 = session.seq, time.monotonic()
    time.sleep(1.0)
    seq1, wall1 = session.seq, time.monotonic()
    session.stop()
    assert not session.running and session.error is None
    assert (seq1 - seq0) / (wall1 - wall0) == pytest.approx(50.0, rel=0.2)
    rec = Result.from_csv(record)
    assert rec.columns == ["ref.y", "plant.y", "pid.y"]
    assert len(rec.time) == session.seq
    assert np.allclose(np.diff(rec.time), 0.02)
    # the same diagram run offline gives the same signals at the recorded times
    offline = cosim.load(MSD).simulate(t_end=float(rec.time[-1]), output_interval=0.02)
    k = len(offline.time)
    assert np.allclose(rec.data[:k, 1], offline["plant.y"][:len(rec.time)], atol=1e-6)


def test_parameter_changes_apply_at_the_next_sample(tmp_path):
    session = LiveSession(cosim.load(MSD), ["plant.y", "pid.y"], rate=100.0)
    session.start()
    wait_for(lambda: session.seq >= 50)
    assert session.plan.fused is not None         # changed inside the fused plan too
    session.set_parameters("pid", {"kp": 0.0, "ki": 0.0, "kd": 0.0})
    wait_for(lambda: session.seq >= 80)
    _, values = session.latest
    session.stop()
    assert values["pid.y"] == pytest.approx([0.0], abs=1e-12)
    assert session.diagram.blocks["pid"].kp == 0.0


def test_bad_parameter_changes_are_refused_before_anything_changes():
    session = LiveSession(cosim.load(MSD), ["plant.y"], rate=50.0)
    session.start()
    try:
        with pytest.raises(ParameterError, match="unknown parameter 'gain'"):
            session.set_parameters("pid", {"gain": 1.0})
        with pytest.raises(ParameterError, match="no block 'nope'"):
            session.set_parameters("nope", {"kp": 1.0})
    finally:
        session.stop()


SCRIPT = textwrap.dedent("""
    import sys, time, cosim
    from cosim.live import LiveSession
    s = LiveSession(cosim.load(sys.argv[1]), ["plant.y", "pid.y"], rate=50.0, record=sys.argv[2])
    s.start()
    while True:
        time.sleep(1)
""")


def test_a_killed_process_keeps_every_row_recorded(tmp_path):
    record = tmp_path / "killed.csv"
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, MSD, str(record)])
    try:
        wait_for(lambda: record.exists() and record.read_text().count("\n") > 40, timeout=120)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    lines = record.read_text().splitlines()
    assert lines[0] == "time,plant.y,pid.y"
    rec = Result.from_csv(record)               # every row whole
    assert len(rec.time) == len(lines) - 1 >= 40
    assert np.allclose(np.diff(rec.time), 0.02)
