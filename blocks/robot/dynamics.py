"""The flexible-joint robot's equations (seed 4.42-4.45, 5.1-5.7) as numba functions.

State x = [qa(3), qad(3), qm(3), qmd(3)]: arm angles and speeds (rad, rad/s)
and motor angles and speeds on the motor side (rad, rad/s). tau: motor
torques (N.m). p: the flat parameter vector of `parameters.PARAM_NAMES`.

Both motor equations work with the link-side quantities of section 4.4:
  e = qa - n qm, ed = qad - n qmd     (twist of the gears, link side)
  F = f(n qmd)                        (friction torque, link side, 4.41)
  arm (4.44):   M(qa) qadd = -C(qa, qad) - G(qa) - K e - D ed
  link-side motor torque balance:  T = tau/n + K e + D ed - F
and then
  motor_form 0 (MOTOR_SEED), Appendix C's literal code: (Imzz/n^2) qmdd = T.
    Appendix C divides by the link-side inertia B = Imzz/n^2 and feeds the
    link-side torque tau/n, which gives the link-side acceleration n qmdd,
    but integrates the result as the motor-side angle qm. So its qmdd is n
    times too large: the model behaves like a motor of inertia Imzz/n.
  motor_form 1 (MOTOR_CONSISTENT), derived from the link-side equation
    (Imzz/n^2) (n qmdd) = T, i.e. Imzz qmdd = tau + n (K e + D ed - F):
    qmdd = n T / Imzz. This is the Lagrangian model with the motor's kinetic
    energy Imzz qmd^2 / 2 and conserves the physical energy.
friction_model: 0 viscous 6.2, f = c v; 1 Coulomb + viscous 6.1,
f = a sign(v) + b v; 2 Appendix C's Ffric, f = Ffric v. With model 1,
stick_mode[j] = 1 holds motor j still (qmdd_j = 0; the friction then takes
whatever `stick_torque` says, as long as |stick_torque| <= a_j); 0 lets it slip,
and a slipping motor at exactly zero speed is held by up to a_j (Karnopp), so
sign(0) never leaves the friction undefined.
"""
import numpy as np
from numba import carray, njit

from cosim.pointers import stack_floats

from . import dynamics_generated as gen
from .parameters import PARAM_INDEX

MOTOR_SEED, MOTOR_CONSISTENT = 0, 1
FRICTION_VISCOUS, FRICTION_COULOMB, FRICTION_SEED = 0, 1, 2
N_STATES = 12

_N = PARAM_INDEX["n1"]
_K = PARAM_INDEX["K1"]
_D = PARAM_INDEX["D1"]
_IM = PARAM_INDEX["Imzz1"]
_A = PARAM_INDEX["a1"]
_B = PARAM_INDEX["b1"]
_C = PARAM_INDEX["c1"]
_F = PARAM_INDEX["Ffric1"]


@njit(cache=True)
def solve3(A, b, out):
    """Solve the 3x3 system A out = b (A row-major, 9 values) by Cramer's rule."""
    c00 = A[4] * A[8] - A[5] * A[7]
    c01 = A[5] * A[6] - A[3] * A[8]
    c02 = A[3] * A[7] - A[4] * A[6]
    det = A[0] * c00 + A[1] * c01 + A[2] * c02
    out[0] = (b[0] * c00 + b[1] * (A[2] * A[7] - A[1] * A[8]) + b[2] * (A[1] * A[5] - A[2] * A[4])) / det
    out[1] = (b[0] * c01 + b[1] * (A[0] * A[8] - A[2] * A[6]) + b[2] * (A[2] * A[3] - A[0] * A[5])) / det
    out[2] = (b[0] * c02 + b[1] * (A[1] * A[6] - A[0] * A[7]) + b[2] * (A[0] * A[4] - A[1] * A[3])) / det


@njit(cache=True)
def friction_torque(p, friction_model, j, v):
    """Link-side friction torque (N.m) of joint j (0-based) at link-side motor speed v (rad/s)."""
    if friction_model == FRICTION_VISCOUS:
        return p[_C + j] * v
    if friction_model == FRICTION_COULOMB:
        return p[_A + j] * np.sign(v) + p[_B + j] * v
    return p[_F + j] * v


@njit(cache=True)
def _friction_slope(p, friction_model, j):
    if friction_model == FRICTION_VISCOUS:
        return p[_C + j]
    if friction_model == FRICTION_COULOMB:
        return p[_B + j]
    return p[_F + j]


@njit(cache=True)
def _motor_gain(p, motor_form, j):
    """qmdd_j per unit of link-side motor torque T_j (1/(kg.m2))."""
    n = p[_N + j]
    if motor_form == MOTOR_SEED:
        return n * n / p[_IM + j]
    return n / p[_IM + j]


@njit(cache=True)
def stick_torque(x, tau, p, friction_model, out):
    """Link-side torque (N.m) friction must hold for each motor to stay stuck (all but Coulomb)."""
    for j in range(3):
        n = p[_N + j]
        viscous = p[_B + j] * n * x[9 + j] if friction_model == FRICTION_COULOMB else 0.0
        out[j] = (tau[j] / n + p[_K + j] * (x[j] - n * x[6 + j])
                  + p[_D + j] * (x[3 + j] - n * x[9 + j]) - viscous)


@njit(cache=True)
def plant_derivatives(x, tau, p, motor_form, friction_model, stick_mode, dx):
    """dx/dt of the plant (4.44, 4.45) into dx (12)."""
    M, C, G = carray(stack_floats(9), 9), carray(stack_floats(3), 3), carray(stack_floats(3), 3)
    rhs, qadd = carray(stack_floats(3), 3), carray(stack_floats(3), 3)
    gen.rigid_terms(x[0:3], x[3:6], p, M, C, G)
    for j in range(3):
        n = p[_N + j]
        spring = p[_K + j] * (x[j] - n * x[6 + j]) + p[_D + j] * (x[3 + j] - n * x[9 + j])
        rhs[j] = -C[j] - G[j] - spring
        v = n * x[9 + j]
        if friction_model == FRICTION_COULOMB and stick_mode[j] != 0.0:
            qmdd = 0.0
        else:
            link = tau[j] / n + spring
            if friction_model == FRICTION_COULOMB and v == 0.0:
                # at exactly zero speed Coulomb friction holds up to a (Karnopp)
                link -= min(max(link, -p[_A + j]), p[_A + j])
            else:
                link -= friction_torque(p, friction_model, j, v)
            qmdd = _motor_gain(p, motor_form, j) * link
        dx[j] = x[3 + j]
        dx[6 + j] = x[9 + j]
        dx[9 + j] = qmdd
    solve3(M, rhs, qadd)
    for j in range(3):          # a loop, not dx[3:6] = qadd: numba compiles no shape-error path
        dx[3 + j] = qadd[j]


@njit(cache=True)
def _set_rows3(J, k, out):
    """J[3:6, k] = out, as a loop (numba then compiles no shape-error path)."""
    for i in range(3):
        J[3 + i, k] = out[i]


@njit(cache=True)
def rigid_model(qa, qad, p):
    """The generated rigid terms at (qa (rad), qad (rad/s)) and their partials:
    M (9, row-major), C, G (3), dM (27: d M / d qa_l at 9 l), dC_dqa, dC_dqad, dG (9)."""
    M = np.empty(9)
    C = np.empty(3)
    G = np.empty(3)
    dM = np.empty(27)
    dC_dqa = np.empty(9)
    dC_dqad = np.empty(9)
    dG = np.empty(9)
    gen.rigid_terms(qa, qad, p, M, C, G)
    gen.rigid_partials(qa, qad, p, dM, dC_dqa, dC_dqad, dG)
    return M, C, G, dM, dC_dqa, dC_dqad, dG


@njit(cache=True)
def plant_jacobian(x, tau, p, motor_form, friction_model, stick_mode, J):
    """Analytic d(dx)/dx (12x12) into J; the Coulomb sign term counts as constant."""
    M, C, G, dM, dC_dqa, dC_dqad, dG = rigid_model(x[0:3], x[3:6], p)
    dx = np.empty(12)
    plant_derivatives(x, tau, p, motor_form, friction_model, stick_mode, dx)
    qadd = dx[3:6]
    J[:, :] = 0.0
    column = np.empty(3)
    out = np.empty(3)
    for k in range(3):
        J[k, 3 + k] = 1.0
        J[6 + k, 9 + k] = 1.0
        n = p[_N + k]
        # d qadd / d qa_k = M^-1 (dr/dqa_k - dM/dqa_k qadd)
        for i in range(3):
            dMq = 0.0
            for j in range(3):
                dMq += dM[9 * k + 3 * i + j] * qadd[j]
            column[i] = -dC_dqa[3 * i + k] - dG[3 * i + k] - dMq
        column[k] -= p[_K + k]
        solve3(M, column, out)
        _set_rows3(J, k, out)
        # d qadd / d qad_k
        for i in range(3):
            column[i] = -dC_dqad[3 * i + k]
        column[k] -= p[_D + k]
        solve3(M, column, out)
        _set_rows3(J, 3 + k, out)
        # d qadd / d qm_k and d qmd_k (only row k of r depends on them)
        column[:] = 0.0
        column[k] = p[_K + k] * n
        solve3(M, column, out)
        _set_rows3(J, 6 + k, out)
        column[k] = p[_D + k] * n
        solve3(M, column, out)
        _set_rows3(J, 9 + k, out)
        if not (friction_model == FRICTION_COULOMB and stick_mode[k] != 0.0):
            gain = _motor_gain(p, motor_form, k)
            J[9 + k, k] = gain * p[_K + k]
            J[9 + k, 3 + k] = gain * p[_D + k]
            J[9 + k, 6 + k] = -gain * p[_K + k] * n
            J[9 + k, 9 + k] = -gain * (p[_D + k] + _friction_slope(p, friction_model, k)) * n


@njit(cache=True)
def plant_input_jacobian(x, tau, p, motor_form, friction_model, stick_mode, Ju):
    """d(dx)/dtau (12x3) into Ju (zeroed): only the motor accelerations depend on tau."""
    for j in range(3):
        if friction_model == FRICTION_COULOMB and (stick_mode[j] != 0.0 or p[_N + j] * x[9 + j] == 0.0):
            continue       # stuck, or held by static friction (Karnopp): tau does not move it
        Ju[9 + j, j] = _motor_gain(p, motor_form, j) / p[_N + j]


@njit(cache=True)
def equilibrium(qa0, p, x0):
    """Rest state at arm angles qa0: qm = (qa0 + K^-1 G(qa0)) / n, speeds 0 (into x0, 12)."""
    G = np.empty(3)
    gen.gravity(qa0, p, G)
    for j in range(3):
        x0[j] = qa0[j]
        x0[3 + j] = 0.0
        x0[6 + j] = (qa0[j] + G[j] / p[_K + j]) / p[_N + j]
        x0[9 + j] = 0.0


@njit(cache=True)
def gravity_feedforward(qa_ref, p, tau):
    """Motor torques holding the arm against gravity, tau_j = n_j G_j(qa_ref) (5.6, 5.7; N.m).

    G_1 is identically 0, so joint 1 gets none, as in the seed."""
    gen.gravity(qa_ref, p, tau)
    for j in range(3):
        tau[j] = p[_N + j] * tau[j]


@njit(cache=True)
def gravity_feedforward_jacobian(qa_ref, p, J):
    """d tau_ff / d qa_ref (3x3) into J: n_j dG_j/dqa_k."""
    dG = rigid_model(qa_ref, np.zeros(3), p)[6]
    for j in range(3):
        for k in range(3):
            J[j, k] = p[_N + j] * dG[3 * j + k]


# Reference generator (5.1-5.4): state w = [w1(3), w2(3), z(3)] with
#   5.1: qad_ref = s/(alpha s + 1) qa_ref    -> qad_ref = (qa_ref - w1)/alpha, w1' = qad_ref
#   5.2: qadd_ref = s/(alpha s + 1) qad_ref  -> qadd_ref = (qad_ref - w2)/alpha, w2' = qadd_ref
#   5.4: (K + s D) z = M qadd_ref + C(qa_ref, qad_ref) + G(qa_ref) + K qa_ref + D qad_ref,
#        z = n qm_ref (link side; the seed's factor 2 is 1/n), z' = (y - K z) / D.

@njit(cache=True)
def refgen_outputs(w, qa_ref, alpha, p, y):
    """y = [qm_ref(3) (rad, motor side), qad_ref(3) (rad/s), qadd_ref(3) (rad/s2)]."""
    for j in range(3):
        qad = (qa_ref[j] - w[j]) / alpha
        y[j] = w[6 + j] / p[_N + j]
        y[3 + j] = qad
        y[6 + j] = (qad - w[3 + j]) / alpha


@njit(cache=True)
def refgen_derivatives(w, qa_ref, alpha, p, dw):
    """dw/dt of the reference generator (9 states) into dw."""
    y = carray(stack_floats(9), 9)
    refgen_outputs(w, qa_ref, alpha, p, y)
    M, C, G = carray(stack_floats(9), 9), carray(stack_floats(3), 3), carray(stack_floats(3), 3)
    gen.rigid_terms(qa_ref, y[3:6], p, M, C, G)
    for j in range(3):
        torque = C[j] + G[j] + p[_K + j] * qa_ref[j] + p[_D + j] * y[3 + j]
        for k in range(3):
            torque += M[3 * j + k] * y[6 + k]
        dw[j] = y[3 + j]
        dw[3 + j] = y[6 + j]
        dw[6 + j] = (torque - p[_K + j] * w[6 + j]) / p[_D + j]


@njit(cache=True)
def refgen_jacobian(w, qa_ref, alpha, p, A):
    """Partials of the reference generator into the zeroed A (18 x 12): rows [y(9), dw(9)],
    columns [w(9), qa_ref(3)]."""
    y = np.empty(9)
    refgen_outputs(w, qa_ref, alpha, p, y)
    M, C, G, dM, dC_dqa, dC_dqad, dG = rigid_model(qa_ref, y[3:6], p)
    a2 = alpha * alpha
    for j in range(3):
        A[j, 6 + j] = 1.0 / p[_N + j]                      # qm_ref = z / n
        A[3 + j, j], A[3 + j, 9 + j] = -1.0 / alpha, 1.0 / alpha         # qad_ref
        A[6 + j, j], A[6 + j, 3 + j], A[6 + j, 9 + j] = -1.0 / a2, -1.0 / alpha, 1.0 / a2
        for c in range(A.shape[1]):     # loops, not row slices: no shape-error path to compile
            A[9 + j, c] = A[3 + j, c]                       # w1' = qad_ref
            A[12 + j, c] = A[6 + j, c]                      # w2' = qadd_ref
    for j in range(3):
        D = p[_D + j]
        for l in range(3):
            t_qa = dC_dqa[3 * j + l] + dG[3 * j + l]
            for k in range(3):
                t_qa += dM[9 * l + 3 * j + k] * y[6 + k]
            if l == j:
                t_qa += p[_K + j]
            t_qad = dC_dqad[3 * j + l] + (D if l == j else 0.0)
            t_qadd = M[3 * j + l]
            A[15 + j, 9 + l] = (t_qa + t_qad / alpha + t_qadd / a2) / D
            A[15 + j, l] = (-t_qad / alpha - t_qadd / a2) / D
            A[15 + j, 3 + l] = -t_qadd / alpha / D
        A[15 + j, 6 + j] = -p[_K + j] / D


@njit(cache=True)
def refgen_equilibrium(qa_ref0, p, w0):
    """Reference-generator state at rest at qa_ref0 (qm_ref = the plant's equilibrium qm)."""
    G = np.empty(3)
    gen.gravity(qa_ref0, p, G)
    for j in range(3):
        w0[j] = qa_ref0[j]
        w0[3 + j] = 0.0
        w0[6 + j] = qa_ref0[j] + G[j] / p[_K + j]


def mechanical_energy(x, p, motor_inertia_factor=1.0):
    """Kinetic + gravity + spring energy (J) of state x.

    The motor's kinetic energy is motor_inertia_factor * Imzz qmd^2 / 2: 1 for
    the physical (consistent) model, 1/n for the energy the literal form keeps."""
    x = np.asarray(x, dtype=np.float64)
    M = np.empty(9)
    P = np.empty(1)
    gen.mass_matrix(x[0:3], p, M)
    gen.potential_energy(x[0:3], p, P)
    qad, qmd = x[3:6], x[9:12]
    n, K, Im = p[_N:_N + 3], p[_K:_K + 3], p[_IM:_IM + 3]
    twist = x[0:3] - n * x[6:9]
    return (0.5 * qad @ M.reshape(3, 3) @ qad + P[0]
            + 0.5 * np.sum(motor_inertia_factor * Im * qmd ** 2) + 0.5 * np.sum(K * twist ** 2))
