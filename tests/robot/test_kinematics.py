"""Forward and inverse kinematics of the robot (seed 4.2, 4.3, Appendices A and B)."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cosim_blocks.robot.kinematics import (
    JOINT_LIMITS,
    LINK_LENGTHS,
    forward_kinematics,
    forward_kinematics_nb,
    homogeneous_transforms,
    inverse_kinematics,
    UnreachableError,
    nearest_branch,
    tool_transform,
    within_limits,
)

L1, L2, L3 = LINK_LENGTHS
DEG = np.pi / 180

joint_angles = st.tuples(*(st.floats(lo, hi) for lo, hi in JOINT_LIMITS)).map(np.array)
any_angles = st.tuples(*(st.floats(-2 * np.pi, 2 * np.pi) for _ in range(3))).map(np.array)


@st.composite
def reachable_points(draw):
    """Points whose distance from joint 2 lies between |L2 - L3| and L2 + L3 (m)."""
    radius = draw(st.floats(abs(L2 - L3), L2 + L3))
    elevation = draw(st.floats(-np.pi / 2, np.pi / 2))
    azimuth = draw(st.floats(-np.pi, np.pi))
    return np.array([0.0, 0.0, L1]) + radius * np.array(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )


def test_forward_kinematics_at_known_poses():
    assert np.allclose(forward_kinematics([0, 0, 0]), [L2 + L3, 0, L1])
    assert np.allclose(forward_kinematics([0, np.pi / 2, 0]), [0, 0, L1 + L2 + L3])
    assert np.allclose(forward_kinematics([np.pi / 2, 0, np.pi / 2]), [0, L2, L1 + L3])
    assert np.allclose(forward_kinematics([np.pi, 0, -np.pi / 2]), [-L2, 0, L1 - L3])


def test_rotation_of_4_8_has_middle_row_0_0_minus_1():
    t_bc = homogeneous_transforms([0.3, 0.4, 0.5])[1]
    assert np.array_equal(t_bc[1], [0, 0, -1, 0])


@settings(max_examples=200, deadline=None)
@given(any_angles)
def test_transforms_are_rigid_and_their_product_is_forward_kinematics(q):
    for t in homogeneous_transforms(q):
        rotation = t[:3, :3]
        assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(rotation), 1.0)
        assert np.array_equal(t[3], [0, 0, 0, 1])
    tool = tool_transform(q) @ np.array([0.0, 0.0, 0.0, 1.0])  # (4.11) with (4.12)
    assert np.allclose(tool[:3], forward_kinematics(q), atol=1e-14)
    assert np.allclose(forward_kinematics_nb(q, LINK_LENGTHS), forward_kinematics(q), atol=1e-15)


def test_forward_kinematics_vectorises_over_rows():
    q = np.array([[0.1, 0.2, 0.3], [-1.0, 2.0, -0.5]])
    assert np.allclose(forward_kinematics(q), [forward_kinematics(row) for row in q])


@settings(max_examples=300, deadline=None)
@given(reachable_points())
def test_every_branch_reaches_the_point(p):
    ik = inverse_kinematics(p)
    assert ik.branches.shape == (4, 3)
    for q in ik.branches:
        assert np.allclose(forward_kinematics(q), p, atol=1e-9)
    assert np.array_equal(ik.valid, [within_limits(q) for q in ik.branches])
    if not ik.valid.any():
        assert "joint limits" in ik.reason


@settings(max_examples=300, deadline=None)
@given(joint_angles)
def test_inverse_of_forward_contains_the_angles(q):
    p = forward_kinematics(q)
    assume(np.hypot(p[0], p[1]) > 1e-6)  # on the z axis theta1 is free: see the axis tests
    ik = inverse_kinematics(p)
    delta = ik.branches[ik.valid] - q
    delta[:, 0] = np.angle(np.exp(1j * delta[:, 0]))  # theta1 = pi and -pi are one pose
    assert np.any(np.all(np.abs(delta) < 1e-6, axis=1))


def test_appendix_b_sign_of_theta3_is_right_and_4_22_is_not():
    p = np.array([0.15, -0.10, 0.25])
    s = np.hypot(p[0], p[1])
    dist = np.hypot(s, p[2] - L1)
    alpha1 = np.arctan2(p[2] - L1, s)
    alpha2 = np.arccos((L2**2 - L3**2 + dist**2) / (2 * L2 * dist))
    beta2 = np.arccos((L2**2 + L3**2 - dist**2) / (2 * L2 * L3))
    th1 = np.arctan2(p[1], p[0])
    assert np.allclose(forward_kinematics([th1, alpha1 + alpha2, beta2 - np.pi]), p)  # Appendix B
    assert not np.allclose(forward_kinematics([th1, alpha1 + alpha2, np.pi - beta2]), p, atol=1e-3)  # (4.22)
    assert np.allclose(inverse_kinematics(p).branches[0], [th1, alpha1 + alpha2, beta2 - np.pi])


def test_branches_follow_appendix_b_order():
    ik = inverse_kinematics([0.25, 0.15, 0.40])
    th1, th2, th3 = ik.branches.T
    assert np.isclose(th1[0], np.arctan2(0.15, 0.25)) and th1[0] == th1[1]
    assert np.isclose(th1[2], th1[0] - np.pi) and th1[2] == th1[3]
    assert th3[0] < 0 < th3[1] and th3[2] == th3[0] and th3[3] == th3[1]
    assert np.all((th2 >= -np.pi / 2) & (th2 <= 3 * np.pi / 2))  # Appendix B's adjustment
    assert ik.valid.all() and ik.reason == ""


def test_point_on_the_z_axis_keeps_the_given_theta1():
    p = np.array([0.0, 0.0, 0.40])  # straight above joint 1, reached with any theta1
    ik = inverse_kinematics(p, theta1=0.7)
    assert ik.valid.all()
    assert np.allclose(ik.branches[:2, 0], 0.7)
    assert np.allclose(ik.branches[2:, 0], 0.7 - np.pi)
    for branch in ik.branches:
        assert np.allclose(forward_kinematics(branch), p, atol=1e-12)
    assert np.isclose(nearest_branch(p, [-1.2, 1.0, 0.5])[0], -1.2)


def test_forward_then_inverse_on_the_z_axis():
    th2 = 80 * DEG  # elbow in front; the tool comes back over joint 1
    th3 = np.arccos(-L2 * np.cos(th2) / L3) - th2
    q = np.array([-2.0, th2, th3])
    p = forward_kinematics(q)
    assert np.hypot(p[0], p[1]) < 1e-15
    assert np.allclose(nearest_branch(p, q), q)


def test_nearest_branch_picks_the_closest_valid_set():
    p = np.array([0.20, 0.05, 0.30])
    ik = inverse_kinematics(p)
    assert ik.valid.all()
    for branch in ik.branches:
        assert np.allclose(nearest_branch(p, branch + 0.05), branch)


@pytest.mark.parametrize(
    "point, why",
    [
        ([0.5, 0.0, 0.2], "exceeds L2 + L3 = 0.405 m"),
        ([0.0, 0.05, 0.17], "less than |L2 - L3| = 0.105 m"),
        ([0.0, 0.0, 0.30], "no inverse-kinematics branch within the joint limits"),
    ],
)
def test_a_point_that_cannot_be_reached_is_a_clear_error(point, why):
    with pytest.raises(UnreachableError) as err:
        nearest_branch(point, [0.0, 0.0, 0.0])
    message = str(err.value)
    assert why in message
    x, y, z = point
    assert f"({100 * x:.6g}, {100 * y:.6g}, {100 * z:.6g}) cm" in message
    assert f"({x:.6g}, {y:.6g}, {z:.6g}) m" in message
    assert "\n" not in message


def test_unreachable_point_has_no_valid_branch():
    ik = inverse_kinematics([1.0, 1.0, 1.0])
    assert not ik.valid.any() and np.isnan(ik.branches).all()
    assert ik.reason.startswith("it is out of reach")


def test_branches_outside_the_joint_limits_are_invalid():
    # Reaching low in front: the elbow-down branch needs theta2 below -30 deg.
    p = forward_kinematics([0.0, -20 * DEG, -100 * DEG])
    ik = inverse_kinematics(p)
    assert ik.valid[0] and not ik.valid[1]
    assert ik.branches[1, 1] < -30 * DEG
