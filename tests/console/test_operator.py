"""The operator's modes and refusals, stepped by hand (no server, no simulation)."""
import numpy as np
import pytest

from cosim_blocks.robot.console.operator import JOG_DEADMAN, Operator, Refused
from cosim_blocks.robot.console.reference import OperatorReference
from cosim_blocks.robot.kinematics import forward_kinematics, inverse_kinematics

A = [-0.5880026035475676, 1.0451619938204273, -2.259608873487382]   # IK branch 1 of A


@pytest.fixture
def op():
    return Operator(OperatorReference("operator", q0=A))


def run(op, t0, t1, dt=0.01):
    """Tick from t0 to t1 (s); returns the times and the references q_ref (rad)."""
    times = np.arange(t0, t1, dt)
    q = []
    for t in times:
        op.tick(t, {})
        q.append(op.q_ref.copy())
    return times, np.array(q)


def test_starts_holding_q0(op):
    _, q = run(op, 0.0, 0.2)
    assert np.allclose(q, A, atol=1e-12)
    assert op.status()["mode"] == "hold"


def test_joint_move_reaches_its_target_within_the_speed_limit(op):
    target = [10.0, 70.0, -100.0]
    reply = op.command({"cmd": "joint_move", "target": target, "speed": 30.0})
    assert "joint move" in reply["message"]
    times, q = run(op, 0.0, 4.0)
    assert np.allclose(np.rad2deg(q[-1]), target, atol=1e-9)
    speed = np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None]
    assert np.rad2deg(speed.max()) <= 30.0 * 1.01
    assert op.status()["mode"] == "hold"       # the move has ended


def test_a_mode_change_never_jumps_the_set_point(op):
    op.command({"cmd": "joint_move", "target": [40.0, 90.0, -60.0], "speed": 60.0})
    run(op, 0.0, 0.4)
    op.command({"cmd": "line", "target": [20.0, 10.0, 35.0], "speed": 5.0})   # mid-move
    _, q = run(op, 0.4, 0.8)
    op.command({"cmd": "stop"})
    _, q2 = run(op, 0.8, 1.0)
    steps = np.abs(np.diff(np.vstack([q, q2]), axis=0))
    assert np.rad2deg(steps.max()) < 0.7        # deg per 10 ms: at most 60 deg/s, no jump


def test_line_move_ends_at_B_on_the_branch_it_reports(op):
    reply = op.command({"cmd": "line", "target": [25.0, 15.0, 40.0], "speed": 10.0})
    assert reply["branch"] == 1 and reply["start_cm"] == pytest.approx([15.0, -10.0, 25.0])
    _, q = run(op, 0.0, 3.5)
    assert np.allclose(forward_kinematics(q[-1]), [0.25, 0.15, 0.40], atol=1e-9)
    ik = inverse_kinematics([0.25, 0.15, 0.40])
    assert np.allclose(ik.branches[0], q[-1], atol=1e-9)


@pytest.mark.parametrize("cmd, message", [
    ({"cmd": "line", "target": [60.0, 0.0, 30.0], "speed": 10.0}, "cannot be reached, it is out of reach"),
    ({"cmd": "line", "target": [20.0, 0.0, -5.0], "speed": 10.0}, "below the floor"),
    ({"cmd": "line", "target": [25.0, 15.0, 40.0], "speed": 80.0}, "above the axes' limit of 60 deg/s"),
    ({"cmd": "joint_move", "target": [0.0, 250.0, 0.0]}, r"outside the joint limits \(4.25\): q2 = 250 deg"),
    ({"cmd": "joint_move", "target": [0.0, 60.0, 0.0], "speed": 90.0}, "exceeds the axes' limit of 60 deg/s"),
    ({"cmd": "goto_joint", "joint": 3, "angle": 140.0, "speed": 10.0}, "q3 = 140 deg outside"),
    ({"cmd": "jog", "joint": 4, "direction": 1, "speed": 10.0}, "joint must be 1, 2 or 3"),
    ({"cmd": "jog", "joint": 1, "direction": 2, "speed": 10.0}, "direction must be"),
    ({"cmd": "joint_move", "target": [0.0, "x", 0.0]}, "target must be a number"),
    ({"cmd": "fly"}, "unknown command 'fly'"),
    # strings, integers beyond floats and speeds so slow that a move lasts 1e300 s (its samples
    # were not finite and the live run died): refused by name
    ({"cmd": "goto_joint", "joint": 1, "angle": "30", "speed": 10.0}, "angle must be a number, got '30'"),
    ({"cmd": "goto_joint", "joint": 1, "angle": 10**400, "speed": 10.0}, "angle must be finite, got 1000"),
    ({"cmd": "goto_joint", "joint": 1, "angle": 10.0, "speed": 1e-300},
     "the speed must be at least 0.1 deg/s, got 1e-300"),
    ({"cmd": "joint_move", "target": [0.0, 60.0, -90.0], "speed": 1e-200}, "at least 0.1 deg/s"),
    ({"cmd": "jog", "joint": 1, "direction": 1, "speed": 0.01}, "at least 0.1 deg/s, got 0.01"),
    ({"cmd": "jog", "joint": "1", "direction": 1, "speed": 10.0}, "joint must be a number, got '1'"),
    ({"cmd": "line", "target": [25.0, 15.0, 40.0], "speed": 1e-300},
     "the line speed must be at least 0.1 cm/s, got 1e-300"),
    ({"cmd": "line", "target": [25.0, 15.0, 10**400], "speed": 10.0}, "target must be finite"),
    ({"cmd": "check_line", "target": [25.0, 15.0, 40.0], "speed": None}, "speed must be a number, got None"),
])
def test_bad_commands_are_refused_and_nothing_moves(op, cmd, message):
    with pytest.raises(Refused, match=message):
        op.command(cmd)
    _, q = run(op, 0.0, 0.5)
    assert np.allclose(q, A, atol=1e-12)


def test_jog_moves_while_held_and_stops_when_the_keep_alive_stops(op, monkeypatch):
    clock = [100.0]
    monkeypatch.setattr("cosim_blocks.robot.console.operator.time.monotonic", lambda: clock[0])
    op.command({"cmd": "jog", "joint": 1, "direction": 1, "speed": 20.0})
    for k in range(50):                         # 0.5 s held, keep-alive every 0.1 s
        clock[0] += 0.01
        if k % 10 == 0:
            op.command({"cmd": "jog", "joint": 1, "direction": 1, "speed": 20.0})
        op.tick(k * 0.01, {})
    moved = np.rad2deg(op.q_ref[0] - A[0])
    assert 2.0 < moved < 10.0                   # trapezoid at 20 deg/s for 0.5 s
    assert np.allclose(op.q_ref[1:], A[1:], atol=1e-12)
    clock[0] += JOG_DEADMAN + 0.05              # the page went quiet
    _, q = run(op, 0.5, 1.0)
    assert np.allclose(q[-1], q[-2]) and op.status()["mode"] == "hold"


def test_emergency_stop_holds_the_measured_angles_and_latches(op):
    op.command({"cmd": "joint_move", "target": [0.0, 90.0, -90.0], "speed": 60.0})
    run(op, 0.0, 0.3)
    measured = op.q_ref + np.deg2rad([0.5, -0.5, 0.2])
    op.command({"cmd": "estop"})
    op.tick(0.3, {"robot.qa": measured})
    _, q = run(op, 0.31, 0.6)
    assert np.allclose(q, measured, atol=1e-12)
    assert op.status()["mode"] == "estop" and op.status()["latched"]
    with pytest.raises(Refused, match="latched"):
        op.command({"cmd": "joint_move", "target": [0.0, 60.0, -90.0]})
    op.command({"cmd": "reset"})
    op.tick(0.6, {"robot.qa": measured})
    assert op.status()["mode"] == "hold" and not op.status()["latched"]
    op.command({"cmd": "joint_move", "target": [0.0, 60.0, -90.0]})
