"""Trajectory planning of the robot (seed 5.2 and Appendix D): quintic profiles, line and joint moves.

Times in s, angles in rad, positions in m. A plan is sampled on N + 1 points and
returned as plain arrays: time (N+1,), q (N+1, 3) and p (N+1, 3), time starting at 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cosim_blocks.robot.kinematics import (
    LINK_LENGTHS,
    UnreachableError,
    describe_point,
    forward_kinematics,
    limit_violations,
    nearest_branch,
)
from cosim.errors import ParameterError

NI_JOINT_SPEED = np.deg2rad(60.0)  # rad/s: the speed limit of the NI 9514 axes (section 7.2)
DEFAULT_JOINT_ACCEL = np.deg2rad(360.0)  # rad/s^2: not in the seed, full speed in 1/6 s
QUINTIC_PEAK_SPEED = 15.0 / 8.0  # peak of ds/dtau of the rest-to-rest quintic s(tau), tau in [0, 1]
QUINTIC_PEAK_ACCEL = 10.0 / np.sqrt(3.0)  # peak of |d2s/dtau2| of the same quintic
STRETCHED_ELBOW_NUDGE = np.deg2rad(0.3)  # Appendix D's trial theta3 when the start has theta3 = 0
MIN_LINE_LENGTH = 1e-12  # m: a shorter line move is no move (one sample at the start)
MIN_JOINT_MOVE = 1e-12  # rad: a smaller joint move is no move (one sample at the start)
STRETCHED_TOL = 1e-6  # rad: |theta3| below this is a stretched arm (IK there is exact to ~1e-8 rad)

_QUINTIC_CONDITIONS = np.array(
    [
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 2, 0, 0, 0],
        [1, 1, 1, 1, 1, 1],
        [0, 1, 2, 3, 4, 5],
        [0, 0, 2, 6, 12, 20],
    ],
    dtype=float,
)


class Trajectory(NamedTuple):
    """A sampled plan: time (N+1,) s, joint angles q (N+1, 3) rad, tool positions p (N+1, 3) m."""

    time: np.ndarray
    q: np.ndarray
    p: np.ndarray


def quintic(t, t_i, t_f, q_i, q_f, v_i=0.0, v_f=0.0, a_i=0.0, a_f=0.0):
    """Quintic polynomial of Appendix D meeting position, velocity and acceleration at t_i and t_f.

    Returns (position, velocity, acceleration) at the times t. Solved in the normalised
    time tau = (t - t_i) / (t_f - t_i) for good conditioning; the polynomial is the same.
    """
    duration = t_f - t_i
    if not duration > 0:
        raise ParameterError(f"quintic: t_f = {t_f} s must be later than t_i = {t_i} s")
    rhs = np.array([q_i, v_i * duration, a_i * duration**2, q_f, v_f * duration, a_f * duration**2], dtype=float)
    b = np.linalg.solve(_QUINTIC_CONDITIONS, rhs)
    tau = (np.asarray(t, dtype=float) - t_i) / duration
    poly = np.polynomial.Polynomial(b)
    return poly(tau), poly.deriv(1)(tau) / duration, poly.deriv(2)(tau) / duration**2


def _check_samples(n: int) -> int:
    if int(n) != n or n < 1:
        raise ParameterError(f"the number of samples N = {n} must be a whole number of at least 1")
    return int(n)


def _check_positive(name: str, value, unit: str) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(value) & (value > 0)):
        raise ParameterError(f"{name} = {value} {unit} must be positive")
    return value


def _check_within_limits(what: str, q) -> np.ndarray:
    q = np.asarray(q, dtype=float).reshape(3)
    violations = limit_violations(q)
    if violations:
        degrees = np.rad2deg(q).round(4).tolist()
        raise ParameterError(f"{what} {degrees} deg are outside the joint limits (4.25): {', '.join(violations)}")
    return q


def _joint_path(q_prev, points, time, max_joint_step, lengths, elbow=0.0) -> np.ndarray:
    """Nearest inverse-kinematics branch at each point, starting next to q_prev.

    elbow (+1 or -1, 0 for none) is the side the elbow bends to while the arm is still
    stretched: the previous theta3 is then taken as elbow * STRETCHED_ELBOW_NUDGE.
    """
    q = np.empty_like(points)
    for k, (point, t) in enumerate(zip(points, time)):
        reference = q_prev
        if elbow and abs(q_prev[2]) < STRETCHED_TOL:
            reference = np.array([q_prev[0], q_prev[1], elbow * STRETCHED_ELBOW_NUDGE])
        try:
            q[k] = nearest_branch(point, reference, lengths)
        except UnreachableError as err:
            raise UnreachableError(f"line move stopped at t = {t:.6g} s (from its start): {err}") from None
        step = np.abs(q[k] - q_prev)
        if k > 0 and step.max() > max_joint_step:
            j = int(np.argmax(step))
            raise UnreachableError(
                f"line move stopped at t = {t:.6g} s (from its start), point {describe_point(point)}: "
                f"joint {j + 1} would jump by "
                f"{np.rad2deg(step[j]):.4g} deg from the previous sample "
                f"(max_joint_step {np.rad2deg(max_joint_step):.4g} deg): "
                "the line passes where no branch continues (the z axis or a joint limit)"
            )
        q_prev = q[k]
    return q


def line_move(q0, target, speed, n=100, lengths=LINK_LENGTHS, max_joint_step=np.pi / 2) -> Trajectory:
    """Straight line in room coordinates from A = FK(q0) to target B (m) at speed (m/s), Appendix D.

    t_f = |AB| / speed; the position along AB follows the rest-to-rest quintic, sampled
    on n + 1 points; at each sample the inverse-kinematics branch nearest to the previous
    sample is taken (the first one nearest to q0). A sample that cannot be reached, or
    where a joint would jump by more than max_joint_step (rad), stops the plan with an
    error naming the point and its time. A move shorter than MIN_LINE_LENGTH gives one sample.
    """
    n = _check_samples(n)
    speed = float(_check_positive("line move speed", speed, "m/s"))
    q0 = _check_within_limits("line move: the start angles q0 =", q0)
    start = forward_kinematics(q0, lengths)
    target = np.asarray(target, dtype=float).reshape(3)
    length = float(np.linalg.norm(target - start))
    if length < MIN_LINE_LENGTH:
        return Trajectory(np.zeros(1), q0[None, :].copy(), start[None, :])
    t_f = length / speed
    time = np.linspace(0.0, t_f, n + 1)
    along, _, _ = quintic(time, 0.0, t_f, 0.0, length)
    points = start + np.outer(along, (target - start) / length)
    points[-1] = target
    if abs(q0[2]) >= STRETCHED_TOL:
        return Trajectory(time, _joint_path(q0, points, time, max_joint_step, lengths), points)
    # Stretched arm (theta3 = 0): both elbows are nearest; try one, then the other (Appendix D).
    first_error = None
    for elbow in (1.0, -1.0):
        try:
            return Trajectory(time, _joint_path(q0, points, time, max_joint_step, lengths, elbow), points)
        except UnreachableError as err:
            first_error = first_error or err
    raise first_error


def _trapezoid(time, t_f, t_blend):
    """Rest-to-rest trapezoidal s(t) from 0 to 1 over [0, t_f] with ramps of t_blend (s)."""
    accel = 1.0 / (t_blend * (t_f - t_blend))
    cruise = 1.0 / (t_f - t_blend)
    return np.where(
        time < t_blend,
        0.5 * accel * time**2,
        np.where(time > t_f - t_blend, 1.0 - 0.5 * accel * (t_f - time) ** 2, cruise * (time - 0.5 * t_blend)),
    )


def joint_move(
    q0, q_target, max_speed=NI_JOINT_SPEED, max_accel=DEFAULT_JOINT_ACCEL, profile="quintic", n=100,
    lengths=LINK_LENGTHS,
) -> Trajectory:
    """Joint-space move from q0 to q_target (rad), all joints synchronised to the slowest.

    Every joint follows the same normalised profile s(t) ("quintic" or "trapezoid"), so the
    path is a straight line in joint space; its duration is the shortest for which no joint
    exceeds max_speed (rad/s) nor max_accel (rad/s^2), scalars or one per joint. Sampled on
    n + 1 points; p = FK(q). A move shorter than MIN_JOINT_MOVE gives one sample.
    """
    n = _check_samples(n)
    q0 = _check_within_limits("joint move: the start angles q0 =", q0)
    q_target = _check_within_limits("joint move: the target angles", q_target)
    max_speed = _check_positive("joint move max_speed", max_speed, "rad/s") * np.ones(3)
    max_accel = _check_positive("joint move max_accel", max_accel, "rad/s^2") * np.ones(3)
    delta = q_target - q0
    if np.max(np.abs(delta)) < MIN_JOINT_MOVE:
        return Trajectory(np.zeros(1), q0[None, :].copy(), forward_kinematics(q0, lengths)[None, :])
    speed_time = np.max(np.abs(delta) / max_speed)  # s: duration at constant top speed
    accel_time2 = np.max(np.abs(delta) / max_accel)  # s^2
    if profile == "quintic":
        t_f = max(QUINTIC_PEAK_SPEED * speed_time, np.sqrt(QUINTIC_PEAK_ACCEL * accel_time2))
        time = np.linspace(0.0, t_f, n + 1)
        s, _, _ = quintic(time, 0.0, t_f, 0.0, 1.0)
    elif profile == "trapezoid":
        if accel_time2 <= speed_time**2:
            t_f, t_blend = speed_time + accel_time2 / speed_time, accel_time2 / speed_time
        else:
            t_f = 2.0 * np.sqrt(accel_time2)
            t_blend = 0.5 * t_f
        time = np.linspace(0.0, t_f, n + 1)
        s = _trapezoid(time, t_f, t_blend)
    else:
        raise ParameterError(f'joint move profile = "{profile}" must be "quintic" or "trapezoid"')
    q = q0 + np.outer(s, delta)
    q[-1] = q_target
    return Trajectory(time, q, forward_kinematics(q, lengths))
