"""Trajectory planning (seed 5.2 and Appendix D): quintic profile, line moves, joint moves."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim_blocks.robot.kinematics import JOINT_LIMITS, UnreachableError, forward_kinematics, nearest_branch
from cosim_blocks.robot.trajectory import NI_JOINT_SPEED, joint_move, line_move, quintic
from cosim.errors import ParameterError

DEG = np.pi / 180
A = np.array([0.15, -0.10, 0.25])  # m, the seed's (6.12)
B = np.array([0.25, 0.15, 0.40])  # m, the seed's (6.13)
Q_AT_A = nearest_branch(A, [0.0, 60 * DEG, -130 * DEG])  # elbow up

joint_angles = st.tuples(*(st.floats(lo, hi) for lo, hi in JOINT_LIMITS)).map(np.array)
finite = st.floats(-10.0, 10.0)


def path_speed(trajectory):
    """Speed along the path (m/s) between samples."""
    return np.linalg.norm(np.diff(trajectory.p, axis=0), axis=1) / np.diff(trajectory.time)


def joint_speeds(trajectory):
    """Joint speeds (rad/s) between samples, (N, 3)."""
    return np.diff(trajectory.q, axis=0) / np.diff(trajectory.time)[:, None]


@settings(max_examples=200, deadline=None)
@given(finite, finite, finite, finite, finite, finite, st.floats(-5.0, 5.0), st.floats(0.1, 20.0))
def test_quintic_meets_its_boundary_conditions(q_i, q_f, v_i, v_f, a_i, a_f, t_i, duration):
    t_f = t_i + duration
    pos, vel, acc = quintic(np.array([t_i, t_f]), t_i, t_f, q_i, q_f, v_i, v_f, a_i, a_f)
    assert np.allclose(pos, [q_i, q_f], atol=1e-9)
    assert np.allclose(vel, [v_i, v_f], atol=1e-9)
    assert np.allclose(acc, [a_i, a_f], atol=1e-9)


def test_quintic_velocity_and_acceleration_are_its_derivatives():
    t = np.linspace(1.0, 3.0, 20001)
    pos, vel, acc = quintic(t, 1.0, 3.0, 0.2, -0.4, 0.5, 0.1, -1.0, 2.0)
    assert np.allclose(np.gradient(pos, t, edge_order=2), vel, atol=1e-6)
    assert np.allclose(np.gradient(vel, t, edge_order=2), acc, atol=1e-5)


def test_rest_to_rest_quintic_peaks_at_15_8_of_the_mean_speed_at_mid_time():
    _, vel, acc = quintic(np.array([1.0]), 0.0, 2.0, 0.0, 3.0)
    assert np.isclose(vel[0], 15 / 8 * 3.0 / 2.0)
    assert np.isclose(acc[0], 0.0, atol=1e-12)


def test_quintic_needs_a_later_end_time():
    with pytest.raises(ParameterError, match="t_f"):
        quintic(0.0, 1.0, 1.0, 0.0, 1.0)


def test_the_seeds_line_move_from_a_to_b_at_10_cm_per_s():
    plan = line_move(Q_AT_A, B, 0.10, n=2000)
    assert np.isclose(plan.time[-1], 3.08, atol=0.005)
    assert np.isclose(plan.time[-1], np.linalg.norm(B - A) / 0.10)
    assert plan.q.shape == plan.p.shape == (2001, 3) and plan.time.shape == (2001,)
    assert np.allclose(plan.p[0], A) and np.array_equal(plan.p[-1], B)
    assert np.allclose(plan.q[0], Q_AT_A)
    assert np.allclose(forward_kinematics(plan.q), plan.p, atol=1e-12)
    assert np.isclose(path_speed(plan).max(), 15 / 8 * np.linalg.norm(B - A) / plan.time[-1], rtol=1e-5)
    assert np.abs(np.diff(plan.q, axis=0)).max() < 1 * DEG  # the nearest branch: no jump


def distance_from_line(points, start, end):
    direction = (end - start) / np.linalg.norm(end - start)
    offset = points - start
    return np.linalg.norm(offset - np.outer(offset @ direction, direction), axis=1)


@settings(max_examples=100, deadline=None)
@given(joint_angles, joint_angles, st.floats(0.01, 1.0))
def test_line_moves_follow_the_line_or_name_the_point_that_stops_them(q0, q_end, speed):
    target = forward_kinematics(q_end)
    start = forward_kinematics(q0)
    try:
        plan = line_move(q0, target, speed, n=40)
    except UnreachableError as err:
        message = str(err)
        assert message.startswith("line move stopped at t = ") and " cm = (" in message and "\n" not in message
        return
    if len(plan.time) == 1:
        assert np.allclose(target, start)
        return
    length = np.linalg.norm(target - start)
    assert np.isclose(plan.time[-1], length / speed)
    assert np.all(distance_from_line(plan.p, start, target) < 1e-12)
    assert np.all(np.diff((plan.p - start) @ (target - start)) >= -1e-15)  # monotone from A to B
    assert np.array_equal(plan.p[-1], target)
    assert np.allclose(forward_kinematics(plan.q), plan.p, atol=1e-9)
    assert np.all(plan.q >= JOINT_LIMITS[:, 0] - 1e-9) and np.all(plan.q <= JOINT_LIMITS[:, 1] + 1e-9)
    assert path_speed(plan).max() <= 15 / 8 * length / plan.time[-1] * (1 + 1e-9)


def test_line_move_peak_speed_is_15_8_of_the_mean():
    plan = line_move(Q_AT_A, B, 0.05, n=1001)  # odd n + 1 sample count puts two samples around mid time
    assert np.isclose(path_speed(plan).max(), 15 / 8 * 0.05, rtol=1e-5)


def test_a_line_out_of_reach_stops_the_plan_naming_the_point_and_its_time():
    with pytest.raises(UnreachableError) as err:
        line_move(Q_AT_A, [0.40, 0.0, 0.30], 0.10, n=100)
    message = str(err.value)
    assert message.startswith("line move stopped at t = ")
    assert " cm = (" in message and ") m cannot be reached, it is out of reach" in message


def test_a_line_move_from_outside_the_joint_limits_is_an_error():
    with pytest.raises(ParameterError, match=r"start angles .* q2 = -40 deg outside \[-30, 210\] deg"):
        line_move([0.0, -40 * DEG, 30 * DEG], B, 0.1)


@pytest.mark.parametrize("speed, n", [(0.0, 10), (-0.1, 10), (0.1, 0), (0.1, 2.5)])
def test_line_move_rejects_bad_speed_or_sample_count(speed, n):
    with pytest.raises(ParameterError):
        line_move(Q_AT_A, B, speed, n=n)


def test_a_line_move_to_where_the_tool_is_gives_one_sample():
    plan = line_move(Q_AT_A, forward_kinematics(Q_AT_A), 0.1)
    assert plan.time.shape == (1,) and plan.q.shape == plan.p.shape == (1, 3)
    assert np.array_equal(plan.q[0], Q_AT_A)


def test_a_stretched_start_tries_the_other_elbow_when_the_first_fails():
    # From the stretched arm at theta2 = 20 deg down to (25, 0, 0) cm only the elbow-up side works.
    plan = line_move([0.0, 20 * DEG, 0.0], [0.25, 0.0, 0.0], 0.1, n=100)
    assert plan.q[-1, 2] < 0
    assert np.allclose(plan.p[-1], [0.25, 0.0, 0.0])


@settings(max_examples=100, deadline=None)
@given(joint_angles, joint_angles, st.sampled_from(["quintic", "trapezoid"]), st.floats(0.2, 3.0),
       st.floats(0.5, 20.0))
def test_joint_moves_respect_the_speed_limit_and_are_synchronised(q0, q_target, profile, max_speed, max_accel):
    plan = joint_move(q0, q_target, max_speed, max_accel, profile=profile, n=400)
    delta = q_target - q0
    if len(plan.time) == 1:
        assert np.abs(delta).max() < 1e-12
        return
    assert np.allclose(plan.q[0], q0) and np.array_equal(plan.q[-1], q_target)
    assert np.allclose(plan.p, forward_kinematics(plan.q))
    speeds = joint_speeds(plan)
    assert np.all(np.abs(speeds) <= max_speed * (1 + 1e-9))
    if profile == "trapezoid":
        accels = np.diff(speeds, axis=0) / np.diff(plan.time)[1:, None]
        assert np.all(np.abs(accels) <= max_accel * (1 + 1e-6))
    # Synchronised: every joint has covered the same fraction of its move at every sample.
    slowest = int(np.argmax(np.abs(delta)))
    fraction = (plan.q[:, slowest] - q0[slowest]) / delta[slowest]
    assert np.allclose(plan.q, q0 + np.outer(fraction, delta), atol=1e-12)


def test_joint_move_at_60_deg_per_s_for_the_seeds_step():
    q_target = np.array([50, 20, 40]) * DEG
    trapezoid = joint_move([0, 0, 0], q_target, profile="trapezoid", n=1000)
    speeds = np.abs(joint_speeds(trapezoid))
    assert np.isclose(speeds[:, 0].max(), 60 * DEG)  # joint 1 is the slowest and cruises at 60 deg/s
    assert np.allclose(speeds.max(axis=0), [60 * DEG, 24 * DEG, 48 * DEG])
    assert np.isclose(trapezoid.time[-1], 50 / 60 + (60 / 360))  # cruise plus one ramp of 1/6 s
    quintic_plan = joint_move([0, 0, 0], q_target, n=1000)
    assert np.isclose(quintic_plan.time[-1], 15 / 8 * 50 / 60)
    assert np.isclose(np.abs(joint_speeds(quintic_plan)[:, 0]).max(), NI_JOINT_SPEED, rtol=1e-5)


def test_joint_move_per_joint_speed_limits():
    plan = joint_move([0, 0, 0], [0.5, 0.5, 0.5], max_speed=[1.0, 0.25, 1.0], profile="trapezoid", n=500)
    assert np.isclose(np.abs(joint_speeds(plan)).max(), 0.25)


def test_short_trapezoid_move_is_a_triangle_within_the_acceleration_limit():
    plan = joint_move([0, 0, 0], [0.01, 0, 0], max_speed=1.0, max_accel=1.0, profile="trapezoid", n=200)
    assert np.isclose(plan.time[-1], 2 * np.sqrt(0.01 / 1.0))


def test_joint_move_errors_name_the_joint_and_the_profile():
    with pytest.raises(ParameterError, match=r"target angles .* q3 = 150 deg outside \[-135, 135\] deg"):
        joint_move([0, 0, 0], [0, 0, 150 * DEG])
    with pytest.raises(ParameterError, match='profile = "cubic"'):
        joint_move([0, 0, 0], [0.1, 0, 0], profile="cubic")
    with pytest.raises(ParameterError, match="max_speed"):
        joint_move([0, 0, 0], [0.1, 0, 0], max_speed=0.0)
