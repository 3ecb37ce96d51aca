"""The plant right-hand side, its Jacobian, equilibrium, energy, reference generator, feed-forward."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from cosim_blocks.robot import dynamics as dy
from cosim_blocks.robot.parameters import PARAM_INDEX, default_vector, load_parameters

from .seed_closed_forms import seed_G

P = default_vector()
N = P[PARAM_INDEX["n1"]:PARAM_INDEX["n1"] + 3]
FREE = np.zeros(3)
FORMS = [(m, f) for m in (dy.MOTOR_SEED, dy.MOTOR_CONSISTENT)
         for f in (dy.FRICTION_VISCOUS, dy.FRICTION_COULOMB, dy.FRICTION_SEED)]
angle = st.floats(-2.0, 2.0)
angles = st.tuples(angle, angle, angle).map(np.array)


def derivatives(x, tau, p=P, motor_form=0, friction=0, stick=FREE):
    dx = np.empty(12)
    dy.plant_derivatives(np.asarray(x, float), np.asarray(tau, float), p, motor_form, friction, stick, dx)
    return dx


def equilibrium(qa0, p=P):
    x0 = np.empty(12)
    dy.equilibrium(np.asarray(qa0, float), p, x0)
    return x0


def holding_torque(qa0, p=P):
    tau = np.empty(3)
    dy.gravity_feedforward(np.asarray(qa0, float), p, tau)
    return tau


@settings(max_examples=40, deadline=None)
@given(angles)
def test_equilibrium_is_an_equilibrium(qa0):
    x0 = equilibrium(qa0)
    tau = holding_torque(qa0)
    np.testing.assert_allclose(tau, N * seed_G(qa0, P), rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(x0[[3, 4, 5, 9, 10, 11]], 0.0)
    for motor_form, friction in FORMS:
        dx = derivatives(x0, tau, motor_form=motor_form, friction=friction)
        np.testing.assert_allclose(dx, 0.0, atol=1e-7)   # rounding of K (qa - n qm) times n^2/Imzz
    # and it is not one without the holding torque where a joint carries gravity
    loaded = np.abs(tau) > 1e-3
    if loaded.any():
        assert np.all(np.abs(derivatives(x0, np.zeros(3))[9:12][loaded]) > 1.0)


def test_gravity_feedforward_is_appendix_e():
    qa2, qa3 = 0.4, -0.7
    g, m2, m3 = 9.81, 1.06, 0.197
    u2 = (g * m2 * (0.121 * np.cos(qa2) + 0.0008 * np.sin(qa2))
          + g * m3 * (0.0286 * np.cos(qa2 + qa3) + 0.0133 * np.sin(qa2 + qa3) + 0.255 * np.cos(qa2))) / 2
    u3 = g * m3 * (0.0286 * np.cos(qa2 + qa3) + 0.0133 * np.sin(qa2 + qa3)) / 2
    np.testing.assert_allclose(holding_torque([0.3, qa2, qa3]), [0.0, u2, u3], rtol=1e-12)


def _random_state(rng):
    x = equilibrium(rng.uniform(-1.5, 1.5, 3))
    x[3:6] = rng.uniform(-2, 2, 3)
    x[6:9] += rng.uniform(-0.01, 0.01, 3)
    x[9:12] = rng.choice([-1, 1], 3) * rng.uniform(0.5, 4, 3)   # away from the Coulomb kink
    return x


@pytest.mark.parametrize("motor_form,friction", FORMS)
@pytest.mark.parametrize("stick", [FREE, np.array([0.0, 1.0, 0.0])])
def test_jacobian_matches_finite_differences(motor_form, friction, stick):
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = _random_state(rng)
        tau = rng.uniform(-3, 3, 3)
        J = np.empty((12, 12))
        dy.plant_jacobian(x, tau, P, motor_form, friction, stick, J)
        fd = np.empty((12, 12))
        for k in range(12):
            h = 1e-6 * max(1.0, abs(x[k]))
            e = np.zeros(12)
            e[k] = h
            fd[:, k] = (derivatives(x + e, tau, P, motor_form, friction, stick)
                        - derivatives(x - e, tau, P, motor_form, friction, stick)) / (2 * h)
        row_scale = np.abs(fd).max(axis=1, keepdims=True) + 1.0
        np.testing.assert_allclose(J / row_scale, fd / row_scale, rtol=0, atol=1e-7)


def test_literal_motor_form_is_n_times_the_consistent_one():
    x = _random_state(np.random.default_rng(1))
    tau = np.array([0.5, -1.0, 2.0])
    seed = derivatives(x, tau, motor_form=dy.MOTOR_SEED)
    consistent = derivatives(x, tau, motor_form=dy.MOTOR_CONSISTENT)
    np.testing.assert_array_equal(seed[:9], consistent[:9])
    np.testing.assert_allclose(seed[9:], N * consistent[9:], rtol=1e-14)
    # Appendix C literally: qmdd = Bsim \ (tau/n + KSim + DSim - FSim), Bsim = Imzz/n^2
    p = load_parameters()
    j = 1
    K, D, F, Im = p["K2"], p["D2"], p["Ffric2"], p["Imzz2"]
    link = tau[j] / 0.5 + K * (x[j] - 0.5 * x[6 + j]) + D * (x[3 + j] - 0.5 * x[9 + j]) - F * 0.5 * x[9 + j]
    assert derivatives(x, tau, friction=dy.FRICTION_SEED)[9 + j] == pytest.approx(link / (Im / 0.25), rel=1e-13)


def test_coulomb_friction_and_stick_mode():
    x = _random_state(np.random.default_rng(3))
    x[10] = 0.0
    tau = np.array([0.1, 0.2, 0.3])
    held = np.empty(3)
    dy.stick_torque(x, tau, P, dy.FRICTION_COULOMB, held)
    stuck = derivatives(x, tau, friction=dy.FRICTION_COULOMB, stick=np.array([0.0, 1.0, 0.0]))
    assert stuck[10] == 0.0
    slipping = derivatives(x, tau, friction=dy.FRICTION_COULOMB)
    # at exactly zero speed a slipping motor is held by up to a (Karnopp)
    a2 = P[PARAM_INDEX["a2"]]
    excess = held[1] - np.clip(held[1], -a2, a2)
    assert slipping[10] == pytest.approx(N[1] ** 2 / P[PARAM_INDEX["Imzz2"]] * excess, rel=1e-12, abs=1e-12)
    strong = derivatives(x, tau + [0, 5.0, 0], friction=dy.FRICTION_COULOMB)
    assert strong[10] == pytest.approx(N[1] ** 2 / P[PARAM_INDEX["Imzz2"]] * (held[1] + 10.0 - a2), rel=1e-12)
    x[10] = 1e-3
    b2 = P[PARAM_INDEX["b2"]]
    dy.stick_torque(x, tau, P, dy.FRICTION_COULOMB, held)
    moving = derivatives(x, tau, friction=dy.FRICTION_COULOMB)
    assert moving[10] == pytest.approx(N[1] ** 2 / P[PARAM_INDEX["Imzz2"]] * (held[1] - a2), rel=1e-12)
    assert dy.friction_torque(P, dy.FRICTION_COULOMB, 1, -2.0) == pytest.approx(-a2 - 2.0 * b2)


def _conservative_params():
    """Gravity and stiffness on; damping and friction off (torque is set to 0 below)."""
    p = load_parameters(overrides={"D1": 0, "D2": 0, "D3": 0, "c1": 0, "c2": 0, "c3": 0}).vector
    return p


def _integrate(p, motor_form, x0, t_end=0.05):
    tau = np.zeros(3)
    return solve_ivp(lambda t, x: derivatives(x, tau, p, motor_form, dy.FRICTION_VISCOUS),
                     (0.0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=False)


def _swinging_start():
    x0 = equilibrium([0.3, 0.6, -0.8])
    x0[3:6] = [1.0, -0.5, 1.5]
    x0[6:9] += [0.02, -0.01, 0.01]
    return x0


def test_energy_is_conserved_by_the_consistent_form():
    p = _conservative_params()
    x0 = _swinging_start()
    sol = _integrate(p, dy.MOTOR_CONSISTENT, x0)
    assert sol.success
    energies = np.array([dy.mechanical_energy(x, p) for x in sol.y.T])
    scale = abs(energies[0]) + 0.5 * x0[3:6] @ x0[3:6]
    assert np.abs(energies - energies[0]).max() < 1e-7 * scale


def test_literal_form_conserves_only_the_energy_of_a_motor_of_inertia_Imzz_over_n():
    """Appendix C's motor equation (Imzz/n^2) qmdd = tau/n + K e + ... has qmdd n times too
    large for a motor of inertia Imzz: the power the gear spring puts into the motor,
    n K e qmd, then raises the motor's Imzz qmd^2/2 by n^2 K e qmd instead. So the
    physical energy (with Imzz) drifts; what is conserved is the energy of a motor of
    inertia Imzz/n."""
    p = _conservative_params()
    x0 = _swinging_start()
    sol = _integrate(p, dy.MOTOR_SEED, x0)
    assert sol.success
    kept = np.array([dy.mechanical_energy(x, p, motor_inertia_factor=1 / N) for x in sol.y.T])
    physical = np.array([dy.mechanical_energy(x, p) for x in sol.y.T])
    scale = abs(kept[0]) + 0.5 * x0[3:6] @ x0[3:6]
    assert np.abs(kept - kept[0]).max() < 1e-7 * scale
    assert np.abs(physical - physical[0]).max() > 1e-3 * scale


def _refgen_step(w, qa_ref, alpha=0.01, p=P):
    dw, y = np.empty(9), np.empty(9)
    dy.refgen_derivatives(w, qa_ref, alpha, p, dw)
    dy.refgen_outputs(w, qa_ref, alpha, p, y)
    return dw, y


@settings(max_examples=20, deadline=None)
@given(angles)
def test_reference_generator_rests_at_the_plant_equilibrium(qa0):
    w0 = np.empty(9)
    dy.refgen_equilibrium(qa0, P, w0)
    dw, y = _refgen_step(w0, qa0)
    np.testing.assert_allclose(dw, 0.0, atol=1e-9)
    np.testing.assert_allclose(y[0:3], equilibrium(qa0)[6:9], rtol=1e-14)
    np.testing.assert_array_equal(y[3:9], 0.0)


def test_reference_generator_solves_5_4_and_settles_after_a_step():
    qa0, qa1 = np.zeros(3), np.radians([50.0, 20.0, 40.0])
    w0 = np.empty(9)
    dy.refgen_equilibrium(qa0, P, w0)
    # 5.4: (K + s D) z = M qadd + C + G + K qa + D qad, checked at a moving state
    w = w0 + np.array([0.1, 0.2, 0.3, 1.0, -2.0, 0.5, 0.01, 0.02, 0.03])
    dw, y = _refgen_step(w, qa1)
    M, C, G = np.empty(9), np.empty(3), np.empty(3)
    from cosim_blocks.robot import dynamics_generated as gen
    gen.rigid_terms(qa1, y[3:6], P, M, C, G)
    K, D = P[PARAM_INDEX["K1"]:PARAM_INDEX["K1"] + 3], P[PARAM_INDEX["D1"]:PARAM_INDEX["D1"] + 3]
    rhs = M.reshape(3, 3) @ y[6:9] + C + G + K * qa1 + D * y[3:6]
    np.testing.assert_allclose(K * w[6:9] + D * dw[6:9], rhs, rtol=1e-12)
    np.testing.assert_allclose(y[3:6], (qa1 - w[0:3]) / 0.01)
    sol = solve_ivp(lambda t, w: _refgen_step(w, qa1)[0], (0, 0.5), w0, method="LSODA", rtol=1e-8, atol=1e-10)
    _, y_end = _refgen_step(sol.y[:, -1], qa1)
    np.testing.assert_allclose(y_end[0:3], equilibrium(qa1)[6:9], atol=1e-6)
