"""Forward and inverse kinematics of the three-axis robot (seed 4.1 to 4.3, Appendices A and B).

Angles in rad, lengths and positions in m. Conventions checked against the seed:
in (4.8) the middle row of the rotation is [0 0 -1] (as Appendix A writes it), and
theta3 = beta2 - pi with theta2 = alpha1 + alpha2 (Appendix B; (4.22) lost a sign).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from cosim.block import Block, Kernel, Param
from cosim.errors import CosimError

LINK_LENGTHS = np.array([0.17, 0.255, 0.15])  # L1, L2, L3 (m), Appendix C
JOINT_LIMITS = np.deg2rad([[-180.0, 180.0], [-30.0, 210.0], [-135.0, 135.0]])  # (4.25), rad

REACH_TOL = 1e-9  # m: a point this close to the workspace boundary counts as on it
LIMIT_TOL = 1e-9  # rad: an angle this close to a joint limit counts as on it
AXIS_TOL = 1e-12  # m: a point this close to the z axis is on it (theta1 is free)


# ----------------------------------------------------------------------------- forward


def homogeneous_transforms(q, lengths=LINK_LENGTHS):
    """The transforms A->B, B->C, C->D, D->E of (4.7) to (4.10), each 4x4, for q (rad)."""
    th1, th2, th3 = np.asarray(q, dtype=float)
    l1, l2, l3 = np.asarray(lengths, dtype=float)
    c1, s1, c2, s2, c3, s3 = np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2), np.cos(th3), np.sin(th3)
    t_ab = np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    t_bc = np.array([[c2, -s2, 0, 0], [0, 0, -1, 0], [s2, c2, 0, l1], [0, 0, 0, 1]], dtype=float)
    t_cd = np.array([[c3, -s3, 0, l2], [s3, c3, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    t_de = np.array([[1, 0, 0, l3], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    return t_ab, t_bc, t_cd, t_de


def tool_transform(q, lengths=LINK_LENGTHS):
    """The transform A->E of (4.11), 4x4: the tool frame in room coordinates."""
    t_ab, t_bc, t_cd, t_de = homogeneous_transforms(q, lengths)
    return t_ab @ t_bc @ t_cd @ t_de


def forward_kinematics(q, lengths=LINK_LENGTHS):
    """Tool position (4.13) in room coordinates (m) for joint angles q (rad), shape (3,) or (n, 3)."""
    q = np.asarray(q, dtype=float)
    l1, l2, l3 = np.asarray(lengths, dtype=float)
    th1, th2, th3 = q[..., 0], q[..., 1], q[..., 2]
    reach = np.cos(th2) * (l3 * np.cos(th3) + l2) - l3 * np.sin(th2) * np.sin(th3)
    height = l3 * np.cos(th2) * np.sin(th3) + np.sin(th2) * (l3 * np.cos(th3) + l2) + l1
    return np.stack([np.cos(th1) * reach, np.sin(th1) * reach, height], axis=-1)


@njit(cache=True)
def forward_kinematics_into(q, lengths, out):
    """Tool position (4.13) of q (3, rad) with lengths (3, m) written into out (3, m)."""
    l1, l2, l3 = lengths[0], lengths[1], lengths[2]
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    c3, s3 = np.cos(q[2]), np.sin(q[2])
    reach = c2 * (l3 * c3 + l2) - l3 * s2 * s3
    out[0] = np.cos(q[0]) * reach
    out[1] = np.sin(q[0]) * reach
    out[2] = l3 * c2 * s3 + s2 * (l3 * c3 + l2) + l1


@njit(cache=True)
def forward_kinematics_nb(q, lengths):
    """Tool position (4.13), numba: q (3, rad), lengths (3, m) -> p (3, m)."""
    out = np.empty(3)
    forward_kinematics_into(q, lengths, out)
    return out


# ----------------------------------------------------------------------------- inverse


class UnreachableError(CosimError):
    """A tool position the robot cannot reach: out of reach or outside the joint limits."""


def describe_point(p) -> str:
    """A point for an error message, in cm and in m."""
    x, y, z = np.asarray(p, dtype=float)
    return f"({100 * x:.6g}, {100 * y:.6g}, {100 * z:.6g}) cm = ({x:.6g}, {y:.6g}, {z:.6g}) m"


@dataclass(frozen=True)
class InverseKinematics:
    """The four joint-angle sets of Appendix B for one point.

    branches: (4, 3) rad, in Appendix B's order (1, 2: theta1 towards the point, elbow
    theta3 <= 0 then >= 0; 3, 4: theta1 turned away); NaN where the point is out of reach.
    valid: (4,) bool, reachable and within the joint limits (4.25).
    reason: why no branch is valid ("" when one is).
    """

    point: np.ndarray
    branches: np.ndarray
    valid: np.ndarray
    reason: str


def _wrap_theta2(th2: float) -> float:
    """Appendix B's adjustment of theta2 into [-pi/2, 3 pi/2]."""
    if th2 > 1.5 * np.pi or th2 < -0.5 * np.pi:
        th2 -= np.sign(th2) * 2.0 * np.pi
    return th2


def limit_violations(q) -> list[str]:
    """The joint limits (4.25) that q violates, as text with 1-based joint numbers."""
    out = []
    for j, (lo, hi) in enumerate(JOINT_LIMITS):
        if not lo - LIMIT_TOL <= q[j] <= hi + LIMIT_TOL:
            bounds = f"[{np.rad2deg(lo):.4g}, {np.rad2deg(hi):.4g}] deg"
            out.append(f"q{j + 1} = {np.rad2deg(q[j]):.4g} deg outside {bounds}")
    return out


def within_limits(q) -> bool:
    """Whether q (3, rad) is within the joint limits (4.25)."""
    return not limit_violations(q)


def _four_times_triangle_area(a: float, b: float, c: float) -> float:
    """4 x the area of the triangle with sides a, b, c (Kahan's stable Heron); 0 if degenerate.

    With it the angles (4.18) and (4.20) are taken by atan2 (sine from the area, cosine
    from the law of cosines), which stays accurate where arccos does not: an arm nearly
    stretched or folded.
    """
    a, b, c = sorted((a, b, c), reverse=True)
    return np.sqrt(max(0.0, (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c))))


def inverse_kinematics(p, lengths=LINK_LENGTHS, theta1: float = 0.0) -> InverseKinematics:
    """The four inverse-kinematics branches of Appendix B for the tool position p (m).

    theta1 (rad) is used for joint 1 when p is on the z axis (x = y = 0), where any
    theta1 reaches the point: pass the previous theta1 to keep it.
    """
    p = np.asarray(p, dtype=float).reshape(3)
    x, y, z = p
    l1, l2, l3 = np.asarray(lengths, dtype=float)
    s = np.hypot(x, y)  # (4.15)
    dist = np.hypot(s, z - l1)  # (4.16): distance from joint 2
    if dist > l2 + l3 + REACH_TOL:
        reason = f"its distance {dist:.6g} m from joint 2 exceeds L2 + L3 = {l2 + l3:.6g} m"
    elif dist < abs(l2 - l3) - REACH_TOL or dist == 0.0:
        reason = f"its distance {dist:.6g} m from joint 2 is less than |L2 - L3| = {abs(l2 - l3):.6g} m"
    else:
        reason = ""
    if reason:
        return InverseKinematics(p, np.full((4, 3), np.nan), np.zeros(4, dtype=bool), "it is out of reach: " + reason)

    th1 = float(theta1) if s <= AXIS_TOL else np.arctan2(y, x)  # (4.14)
    alpha1 = np.arctan2(z - l1, s)  # (4.17)
    area4 = _four_times_triangle_area(l2, l3, dist)
    alpha2 = np.arctan2(area4 / (2 * l2 * dist), (l2**2 - l3**2 + dist**2) / (2 * l2 * dist))  # (4.18)
    beta2 = np.arctan2(area4 / (2 * l2 * l3), (l2**2 + l3**2 - dist**2) / (2 * l2 * l3))  # (4.20)
    th3 = beta2 - np.pi  # Appendix B
    th1_away = th1 + np.pi if th1 <= 0 else th1 - np.pi
    th2_1 = alpha1 + alpha2
    th2_2 = alpha1 - alpha2
    branches = np.array(
        [
            [th1, _wrap_theta2(th2_1), th3],
            [th1, _wrap_theta2(th2_2), -th3],
            [th1_away, _wrap_theta2(-np.pi - th2_2), th3],
            [th1_away, _wrap_theta2(np.pi - th2_1), -th3],
        ]
    )
    violations = [limit_violations(b) for b in branches]
    valid = np.array([not v for v in violations])
    if not valid.any():
        reason = "it has no inverse-kinematics branch within the joint limits (4.25): " + "; ".join(
            f"branch {i + 1}: {', '.join(v)}" for i, v in enumerate(violations)
        )
    return InverseKinematics(p, branches, valid, reason)


def nearest_branch(p, q_prev, lengths=LINK_LENGTHS) -> np.ndarray:
    """The valid inverse-kinematics branch for p (m) nearest to q_prev (3, rad): least sum of squares.

    Raises UnreachableError naming the point and why when it is out of reach or no branch
    is within the joint limits.
    """
    q_prev = np.asarray(q_prev, dtype=float)
    ik = inverse_kinematics(p, lengths, theta1=q_prev[0])
    if not ik.valid.any():
        raise UnreachableError(f"the point {describe_point(p)} cannot be reached, {ik.reason}")
    candidates = ik.branches[ik.valid]
    return candidates[np.argmin(np.sum((candidates - q_prev) ** 2, axis=1))].copy()


# ----------------------------------------------------------------------------- block


@njit(cache=True)
def _forward_kinematics_out(t, x, d, u, p, y):
    forward_kinematics_into(u, p, y)


class ForwardKinematics(Block):
    """Tool position p (m) in room coordinates from the joint angles q (rad), (4.13)."""

    params = {
        "lengths": Param(LINK_LENGTHS.tolist(), "m", "link lengths L1, L2, L3 (Appendix C)", size=3, min=0.0),
    }

    def setup(self):
        self.add_input("q", 3, "rad", doc="joint angles")
        self.add_output("p", 3, "m", feedthrough=True, doc="tool position in room coordinates")

    def kernel(self):
        return Kernel(output=_forward_kinematics_out, params=np.asarray(self.lengths, dtype=float))

    def c_code(self):
        """C fragment (blocks/robot/c/robot_blocks.c) with the link lengths."""
        from cosim_blocks.ccode import real

        from .ccode import robot_fragment
        return robot_fragment(self, "forward_kinematics", "jacobian", real_parameters=(real(self, "lengths"),), model=False)
