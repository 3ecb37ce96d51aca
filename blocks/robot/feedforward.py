"""The JointController's model feed-forward: the motor torques of the reference trajectory.

With feed_forward_terms = "model" the controller adds, instead of the gravity
torques n G(qa_ref) alone (seed 5.6, 5.7),
  tau_ff = n (M(qa_ref) qadd_ref + C(qa_ref, qad_ref) + G(qa_ref))    (N.m, motor side)
from the reference generator's speed and acceleration estimates (5.1, 5.2)
through the controller's own copy of the rigid model (dynamics_generated's
M, C, G; the same terms the reference generator's 5.4 uses).
"""
import numpy as np
from numba import njit

from . import dynamics_generated as gen
from .dynamics import rigid_model
from .parameters import PARAM_INDEX

_N = PARAM_INDEX["n1"]


@njit(cache=True)
def model_feedforward(qa, qad, qadd, p, tau):
    """tau (3, N.m) = n (M(qa) qadd + C(qa, qad) + G(qa)); qa (rad), qad (rad/s), qadd (rad/s2)."""
    M = np.empty(9)
    C = np.empty(3)
    G = np.empty(3)
    gen.rigid_terms(qa, qad, p, M, C, G)
    for j in range(3):
        torque = C[j] + G[j]
        for k in range(3):
            torque += M[3 * j + k] * qadd[k]
        tau[j] = p[_N + j] * torque


@njit(cache=True)
def model_feedforward_jacobian(qa, qad, qadd, p, J):
    """d tau_ff / d [qa(3), qad(3), qadd(3)] into J (3 x 9)."""
    M, C, G, dM, dC_dqa, dC_dqad, dG = rigid_model(qa, qad, p)
    for j in range(3):
        n = p[_N + j]
        for l in range(3):
            d_qa = dC_dqa[3 * j + l] + dG[3 * j + l]
            for k in range(3):
                d_qa += dM[9 * l + 3 * j + k] * qadd[k]
            J[j, l] = n * d_qa
            J[j, 3 + l] = n * dC_dqad[3 * j + l]
            J[j, 6 + l] = n * M[3 * j + l]
