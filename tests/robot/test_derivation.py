"""The derived M, C, G against the seed's closed forms and the textbook identities."""
import re

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim_blocks.robot import codegen
from cosim_blocks.robot import dynamics_generated as gen
from cosim_blocks.robot.derivation import QD, Q, derive
from cosim_blocks.robot.parameters import NP, PARAM_NAMES, default_vector

from .seed_closed_forms import seed_C, seed_G, seed_M

angle = st.floats(-np.pi, np.pi)
speed = st.floats(-5.0, 5.0)
angles = st.tuples(angle, angle, angle).map(np.array)
speeds = st.tuples(speed, speed, speed).map(np.array)
# every parameter scaled by a factor in [0.5, 1.5] (keeps signs; Gz3 = 0 gets an offset below)
scale_vectors = st.lists(st.floats(0.5, 1.5), min_size=NP, max_size=NP).map(np.array)
SETTINGS = settings(max_examples=60, deadline=None)


def _params(scales):
    p = default_vector() * scales
    p[14] += 0.01 * (scales[14] - 1.0)  # Gz3 = 0 in Appendix C: give it a value too
    return p


def _M(qa, p):
    M = np.empty(9)
    gen.mass_matrix(qa, p, M)
    return M.reshape(3, 3)


def _G(qa, p):
    G = np.empty(3)
    gen.gravity(qa, p, G)
    return G


@SETTINGS
@given(angles, scale_vectors)
def test_M_equals_seed_closed_form(qa, scales):
    p = _params(scales)
    np.testing.assert_allclose(_M(qa, p), seed_M(qa, p), rtol=1e-12, atol=1e-15)


@SETTINGS
@given(angles, scale_vectors)
def test_G_equals_seed_closed_form(qa, scales):
    p = _params(scales)
    np.testing.assert_allclose(_G(qa, p), seed_G(qa, p), rtol=1e-12, atol=1e-14)


@SETTINGS
@given(angles)
def test_M_symmetric_positive_definite(qa):
    M = _M(qa, default_vector())
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0.0


@SETTINGS
@given(angles, speeds, scale_vectors)
def test_Mdot_minus_2C_is_skew_symmetric(qa, qad, scales):
    p = _params(scales)
    dM, dC_dqa, dC_dqad, dG = np.empty(27), np.empty(9), np.empty(9), np.empty(9)
    gen.rigid_partials(qa, qad, p, dM, dC_dqa, dC_dqad, dG)
    Mdot = np.tensordot(qad, dM.reshape(3, 3, 3), axes=1)
    Cm = np.empty(9)
    gen.coriolis_matrix(qa, qad, p, Cm)
    N = Mdot - 2.0 * Cm.reshape(3, 3)
    np.testing.assert_allclose(N, -N.T, atol=1e-12 * (1 + np.abs(Mdot).max()))


@SETTINGS
@given(angles, speeds)
def test_C_vector_is_coriolis_matrix_times_speed(qa, qad):
    p = default_vector()
    M, C, G, Cm = np.empty(9), np.empty(3), np.empty(3), np.empty(9)
    gen.rigid_terms(qa, qad, p, M, C, G)
    gen.coriolis_matrix(qa, qad, p, Cm)
    np.testing.assert_allclose(C, Cm.reshape(3, 3) @ qad, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(M.reshape(3, 3), _M(qa, p), rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(G, _G(qa, p), rtol=1e-14, atol=1e-16)


def _central(f, x, h=1e-6):
    cols = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


@SETTINGS
@given(angles, speeds)
def test_G_is_gradient_of_potential_and_partials_match_differences(qa, qad):
    p = default_vector()

    def potential(q):
        P = np.empty(1)
        gen.potential_energy(q, p, P)
        return P

    np.testing.assert_allclose(_central(potential, qa)[0], _G(qa, p), atol=1e-8)

    def C_of(q, qd):
        M, C, G = np.empty(9), np.empty(3), np.empty(3)
        gen.rigid_terms(q, qd, p, M, C, G)
        return C

    dM, dC_dqa, dC_dqad, dG = np.empty(27), np.empty(9), np.empty(9), np.empty(9)
    gen.rigid_partials(qa, qad, p, dM, dC_dqa, dC_dqad, dG)
    fd_dM = _central(lambda q: _M(q, p), qa)           # [i, j, k]
    np.testing.assert_allclose(dM.reshape(3, 3, 3), np.moveaxis(fd_dM, -1, 0), atol=1e-8)
    np.testing.assert_allclose(dG.reshape(3, 3), _central(lambda q: _G(q, p), qa), atol=1e-7)
    np.testing.assert_allclose(dC_dqa.reshape(3, 3), _central(lambda q: C_of(q, qad), qa), atol=1e-7)
    np.testing.assert_allclose(dC_dqad.reshape(3, 3), _central(lambda qd: C_of(qa, qd), qad), atol=1e-7)


def test_generated_code_evaluates_the_fresh_derivation():
    """The committed numba code computes what a fresh derivation says (any sympy version)."""
    fresh = derive()
    args = (*Q, *QD, *(sp.Symbol(n, real=True) for n in PARAM_NAMES))
    exprs = [*fresh.M, *fresh.C, *fresh.G, *fresh.coriolis_matrix, *fresh.dG_dqa,
             *fresh.dC_dqa, *fresh.dC_dqad, *(e for m in fresh.dM_dqa for e in m)]
    evaluate = sp.lambdify(args, exprs, modules="math", cse=True)
    rng = np.random.default_rng(2)
    for _ in range(5):
        qa, qad = rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)
        p = _params(rng.uniform(0.5, 1.5, NP))
        expected = np.array(evaluate(*qa, *qad, *p))
        M, C, G, Cm = np.empty(9), np.empty(3), np.empty(3), np.empty(9)
        dM, dC_dqa, dC_dqad, dG = np.empty(27), np.empty(9), np.empty(9), np.empty(9)
        gen.rigid_terms(qa, qad, p, M, C, G)
        gen.coriolis_matrix(qa, qad, p, Cm)
        gen.rigid_partials(qa, qad, p, dM, dC_dqa, dC_dqad, dG)
        ours = np.concatenate([M, C, G, Cm, dG, dC_dqa, dC_dqad, dM])
        np.testing.assert_allclose(ours, expected, rtol=1e-11, atol=1e-14)


def test_generated_files_are_up_to_date():
    """A fresh derivation generates exactly the committed code (run the codegen if this fails).

    cse output can change between sympy versions: the text is compared only under the
    version that wrote it (the numeric test above covers the others)."""
    written_with = re.search(r"with sympy (\S+):", codegen.PY_FILE.read_text()).group(1)
    if written_with != sp.__version__:
        pytest.skip(f"generated with sympy {written_with}, running {sp.__version__}")
    assert codegen.PY_FILE.read_text() == codegen.python_source()
    assert codegen.C_FILE.read_text() == codegen.c_source()
    assert codegen.H_FILE.read_text() == codegen.c_header()


def test_the_c_code_takes_sin_and_cos_of_the_arm_angles_alone():
    """The C functions take the sines and cosines of 2 q2, q2 + q3, ... from those of q2 and q3
    (sum and double-angle formulas: two sincos a call, not six); the numba code calls them
    on the combined angles. tests/robot/test_robot_c.py compares the two."""
    c = codegen.c_source()
    calls = re.findall(r"\b(sin|cos)\(([^()]*)\)", c)
    assert calls and {arg for _, arg in calls} == {"q2", "q3"}
    assert "sin(t" in codegen.python_source().replace("math.", "")


def _C(qa, qad, p):
    M, C, G = np.empty(9), np.empty(3), np.empty(3)
    gen.rigid_terms(qa, qad, p, M, C, G)
    return C


@SETTINGS
@given(angles, angle, scale_vectors)
def test_centrifugal_terms_equal_the_seed_CSim(qa, speed_value, scales):
    p = _params(scales)
    for j in range(3):
        qad = np.zeros(3)
        qad[j] = speed_value
        np.testing.assert_allclose(_C(qa, qad, p), seed_C(qa, qad, p), rtol=1e-10, atol=1e-14)


def test_seed_CSim_cross_terms_break_the_energy_identity_the_derivation_keeps():
    """qd^T C = qd^T Mdot qd / 2 (no power from Coriolis forces) holds for the derived C but not
    for Appendix C's CSim: e.g. its q1d q2d term in row 1 is about half of dM11/dq2, the
    value the Christoffel symbols c_121 + c_211 give."""
    p = default_vector()
    qa, qad = np.array([0.3, 0.7, -0.4]), np.array([1.0, -0.8, 0.6])
    dM, dC_dqa, dC_dqad, dG = np.empty(27), np.empty(9), np.empty(9), np.empty(9)
    gen.rigid_partials(qa, qad, p, dM, dC_dqa, dC_dqad, dG)
    half_power = 0.5 * qad @ np.tensordot(qad, dM.reshape(3, 3, 3), axes=1) @ qad
    assert qad @ _C(qa, qad, p) == pytest.approx(half_power, rel=1e-12)
    assert abs(qad @ seed_C(qa, qad, p) - half_power) > 0.1 * abs(half_power)
    e1, e2 = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    dM11_dq2 = dM[9 * 1 + 0]
    ours = _C(qa, e1 + e2, p) - _C(qa, e1, p) - _C(qa, e2, p)
    seeds = seed_C(qa, e1 + e2, p) - seed_C(qa, e1, p) - seed_C(qa, e2, p)
    assert ours[0] == pytest.approx(dM11_dq2, rel=1e-10)
    assert 0.4 < seeds[0] / dM11_dq2 < 0.6
