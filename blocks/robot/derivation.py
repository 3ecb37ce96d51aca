"""Symbolic rigid-body dynamics of the robot arm (seed section 4.4), with sympy.

From the link data (masses m_i, centres of gravity G_i and inertia tensors I_i
in the link frames {B}, {C}, {D}, lengths L_i; all symbols named as in
`parameters.PARAM_NAMES`) this derives, for the arm angles qa = (q1, q2, q3):

- M(qa), the joint-space inertia matrix (4.34), with the angular-velocity
  Jacobians (4.29-4.31) taken from the rotations themselves
  (skew(J_w qd) = dR/dt R^T) and the linear ones (4.32) as d(centre of gravity)/dqa;
- the Christoffel symbols c_ijk (4.35), the Coriolis matrix C_kj = sum_i c_ijk qd_i
  (4.37) and the vector C = C_matrix qd (4.36);
- G(qa) = dP/dqa (4.38), P the potential energy of gravity (g along -z of {A});
- the partial derivatives dM/dqa, dC/dqa, dC/dqad and dG/dqa that an analytic
  Jacobian of the plant needs.

Conventions checked against the seed: the frames are (4.7)-(4.10) with the
middle row of (4.8) = [0 0 -1] (as Appendix A writes it), and the products of
inertia enter the tensor negated (CAD convention). With these, M and G equal
Appendix C's closed forms MSim and GSim.
"""
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp
from sympy.simplify.fu import TR8

from .parameters import PARAM_NAMES

Q = sp.symbols("q1:4", real=True)
QD = sp.symbols("qd1:4", real=True)
P = {name: sp.Symbol(name, real=True) for name in PARAM_NAMES}


def _transform(rotation, translation):
    return sp.Matrix(sp.BlockMatrix([[rotation, sp.Matrix(translation)],
                                     [sp.zeros(1, 3), sp.ones(1, 1)]]))


def link_frames():
    """Homogeneous transforms {A}->{B}, {A}->{C}, {A}->{D} of links 1, 2, 3."""
    q1, q2, q3 = Q
    c, s = sp.cos, sp.sin
    t_ab = _transform(sp.Matrix([[c(q1), -s(q1), 0], [s(q1), c(q1), 0], [0, 0, 1]]), [0, 0, 0])
    t_bc = _transform(sp.Matrix([[c(q2), -s(q2), 0], [0, 0, -1], [s(q2), c(q2), 0]]),
                      [0, 0, P["L1"]])
    t_cd = _transform(sp.Matrix([[c(q3), -s(q3), 0], [s(q3), c(q3), 0], [0, 0, 1]]),
                      [P["L2"], 0, 0])
    t_ac = t_ab * t_bc
    return t_ab, t_ac, t_ac * t_cd


def inertia_tensor(j):
    """Inertia tensor of link j about its centre of gravity, in its own frame (CAD signs)."""
    p = {k: P[f"{k}{j}"] for k in ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")}
    return sp.Matrix([[p["Ixx"], -p["Ixy"], -p["Ixz"]],
                      [-p["Ixy"], p["Iyy"], -p["Iyz"]],
                      [-p["Ixz"], -p["Iyz"], p["Izz"]]])


def _vee(skew):
    return sp.Matrix([skew[2, 1], skew[0, 2], skew[1, 0]])


def _angular_jacobian(rotation):
    columns = [_vee((rotation.diff(q) * rotation.T).applyfunc(_trig_simplify)) for q in Q]
    return sp.Matrix.hstack(*columns)


def _trig_simplify(expr):
    """Products and powers of sin/cos -> sums of sin/cos of sums (product-to-sum to a fixed point)."""
    expr = sp.expand(expr)
    while True:
        linear = sp.expand(TR8(expr))
        if linear == expr:
            return expr
        expr = linear


@dataclass(frozen=True)
class RigidDynamics:
    """M (3x3), Coriolis matrix (3x3), C vector (3), G (3) and their partials."""

    M: sp.Matrix
    coriolis_matrix: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    potential: sp.Expr     # P(qa), G = dP/dqa
    dM_dqa: tuple          # dM_dqa[k] = dM/dq_k (3x3)
    dC_dqa: sp.Matrix      # [i, k] = dC_i/dq_k
    dC_dqad: sp.Matrix     # [i, k] = dC_i/dqd_k
    dG_dqa: sp.Matrix      # [i, k] = dG_i/dq_k


def inertia_matrix():
    """M(qa) of (4.34), sum over links of m Jv^T Jv + Jw^T R I R^T Jw."""
    M = sp.zeros(3, 3)
    for j, frame in enumerate(link_frames(), start=1):
        rotation = frame[:3, :3]
        centre = (frame * sp.Matrix([P[f"Gx{j}"], P[f"Gy{j}"], P[f"Gz{j}"], 1]))[:3, 0]
        jv = centre.jacobian(Q)
        jw = _angular_jacobian(rotation)
        M += P[f"m{j}"] * jv.T * jv + jw.T * rotation * inertia_tensor(j) * rotation.T * jw
    return M.applyfunc(_trig_simplify)


def potential_energy():
    """Gravity potential of the three links (z of {A} up)."""
    energy = 0
    for j, frame in enumerate(link_frames(), start=1):
        z = (frame * sp.Matrix([P[f"Gx{j}"], P[f"Gy{j}"], P[f"Gz{j}"], 1]))[2, 0]
        energy += P[f"m{j}"] * P["g"] * z
    return energy


def christoffel(M):
    """c[i][j][k] of (4.35)."""
    return [[[sp.Rational(1, 2) * (M[k, j].diff(Q[i]) + M[k, i].diff(Q[j]) - M[i, j].diff(Q[k]))
              for k in range(3)] for j in range(3)] for i in range(3)]


@lru_cache(maxsize=1)
def derive():
    """The whole derivation (about a second)."""
    M = inertia_matrix()
    c = christoffel(M)
    coriolis = sp.Matrix(3, 3, lambda k, j: sp.expand(sum(c[i][j][k] * QD[i] for i in range(3))))
    qd = sp.Matrix(QD)
    C = (coriolis * qd).applyfunc(sp.expand)
    potential = _trig_simplify(potential_energy())
    G = sp.Matrix([potential]).jacobian(Q).T.applyfunc(_trig_simplify)
    return RigidDynamics(
        M=M, coriolis_matrix=coriolis, C=C, G=G, potential=potential,
        dM_dqa=tuple(M.diff(q) for q in Q),
        dC_dqa=C.jacobian(Q), dC_dqad=C.jacobian(QD), dG_dqa=G.jacobian(Q))
