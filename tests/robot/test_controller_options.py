"""JointController's two structures beyond the seed: the model's feed-forward (inertia, Coriolis and
gravity torques of the reference trajectory) and gains scheduled on the joint angles 2 and 3."""
import numpy as np
import pytest

import cosim
from cosim.errors import ParameterError
from cosim.fmi.errors import ExportError
from cosim.identify.linearize import jacobian_fd
from cosim_blocks.robot import dynamics_generated as gen
from cosim_blocks.robot.controller import JointController, _controller_jacobian
from cosim_blocks.robot.parameters import PARAM_INDEX, default_vector

P = default_vector()
N = P[PARAM_INDEX["n1"]:PARAM_INDEX["n1"] + 3]
QA, QAD, QADD = np.radians([10.0, 50.0, -30.0]), np.array([0.4, -0.7, 1.1]), np.array([3.0, -2.0, 5.0])
GRID2, GRID3 = [0.0, 1.0, 2.5], [-1.0, 1.0]


def _table():
    """Gains linear along both axes: [P(3), I(3), D(3)] = base * (3 + q2 + 0.5 q3)."""
    base = np.array([1.0, 2.0, 3.0, 0.5, 1.0, 2.0, 0.1, 0.2, 0.3])
    return np.array([[base * (3.0 + a + 0.5 * b) for b in GRID3] for a in GRID2]).reshape(3, 2, 3, 3)


def _call(block, x, u):
    inputs = tuple(u[3 * k:3 * k + 3] for k in range(len(block.inputs)))
    return block.output(0.0, x, block.d0, inputs)[0], block.derivative(0.0, x, block.d0, inputs)


def test_the_model_feed_forward_is_n_times_the_rigid_torques_of_the_reference():
    c = JointController("c", feed_forward=True, feed_forward_terms="model", D=0.0, scales={"m3": 1.2})
    assert [p.name for p in c.inputs] == ["qa_ref", "qm_ref", "qm", "qad_ref", "qadd_ref"]
    p = default_vector()
    p[PARAM_INDEX["m3"]] *= 1.2                     # its own model
    M, C, G = np.empty(9), np.empty(3), np.empty(3)
    gen.rigid_terms(QA, QAD, p, M, C, G)
    tau, _ = _call(c, np.zeros(6), np.concatenate([QA, np.zeros(6), QAD, QADD]))
    np.testing.assert_allclose(tau, N * (M.reshape(3, 3) @ QADD + C + G), rtol=1e-13)
    at_rest, _ = _call(c, np.zeros(6), np.concatenate([QA, np.zeros(12)]))
    gravity, _ = _call(JointController("g", feed_forward=True, D=0.0, scales={"m3": 1.2}), np.zeros(6),
                       np.concatenate([QA, np.zeros(6)]))
    np.testing.assert_allclose(at_rest, gravity, rtol=1e-13)          # without motion: the seed's gravity terms
    assert [p.name for p in JointController("c", feed_forward_terms="model").inputs] == ["qa_ref", "qm_ref", "qm"]


def test_the_schedule_interpolates_the_table_and_holds_its_edges():
    c = JointController("c", schedule_q2=GRID2, schedule_q3=GRID3, gain_table=_table().tolist(), N=50.0,
                        anti_windup="none", torque_limit=1e6)
    e = np.array([0.01, -0.02, 0.03])

    def gains(q2, q3):      # the P and I terms read back: filters at e cancel D, integrals 0
        tau, dx = _call(c, np.concatenate([np.zeros(3), e]), np.concatenate([[0.3, q2, q3], e, np.zeros(3)]))
        return np.concatenate([tau / e, dx[:3] / e])

    base = np.array([1.0, 2.0, 3.0, 0.5, 1.0, 2.0])
    for q2, q3 in ((1.0, 1.0), (0.4, -0.2), (2.0, 0.7)):              # bilinear in the table, exact
        np.testing.assert_allclose(gains(q2, q3), base * (3.0 + q2 + 0.5 * q3), rtol=1e-12)
    np.testing.assert_allclose(gains(-3.0, 4.0), gains(0.0, 1.0), rtol=1e-14)      # held outside the grid
    gains_kw = dict(P=[4.0, 8.0, 12.0], I=[2.0, 4.0, 8.0], D=[0.1, 0.2, 0.3])
    one = JointController("o", schedule_q2=[1.0], schedule_q3=[0.0], gain_table=[[list(gains_kw.values())]], N=50.0)
    fixed = JointController("f", N=50.0, **gains_kw)
    u = np.concatenate([QA, e, np.zeros(3)])
    x = np.array([0.1, 0.0, -0.1, 0.0, 0.01, 0.0])
    for got, want in zip(_call(one, x, u), _call(fixed, x, u)):
        np.testing.assert_allclose(got, want, rtol=1e-14)               # a one-point table: fixed gains


@pytest.mark.parametrize("bad, message", [
    (dict(schedule_q2=[1.0, 0.5], schedule_q3=[0.0], gain_table=np.ones((2, 1, 3, 3)).tolist()), "'schedule_q2': needs ascending"),
    (dict(schedule_q2=[0.0, 1.0], schedule_q3=[0.0], gain_table=np.ones((2, 2, 3, 3)).tolist()), "'gain_table': needs 2 x 1 x 3"),
    (dict(schedule_q2=[0.0], schedule_q3=[0.0], gain_table=(-np.ones((1, 1, 3, 3))).tolist()), "'gain_table': needs finite gains >= 0"),
])
def test_a_bad_schedule_is_refused_naming_the_parameter(bad, message):
    with pytest.raises(ParameterError, match=f"block 'c' \\(JointController\\), parameter {message}"):
        JointController("c", **bad)


@pytest.mark.parametrize("kwargs", [dict(feed_forward=True, feed_forward_terms="model", I=[0.5, 1.0, 2.0]),
                                    dict(feed_forward=True, feed_forward_terms="model", derivative_weight=0.3,
                                         anti_windup="backcalc", I=1.0, torque_limit=0.5),
                                    dict(schedule_q2=GRID2, schedule_q3=GRID3, gain_table=_table().tolist(),
                                         derivative_weight=0.25, feed_forward=True, torque_limit=1e3),
                                    dict(schedule_q2=GRID2, schedule_q3=GRID3, gain_table=_table().tolist(),
                                         anti_windup="backcalc", torque_limit=0.5, feed_forward=True,
                                         feed_forward_terms="model")])
def test_the_jacobian_agrees_with_differences(kwargs):
    c = JointController("c", P=[1.0, 2.0, 3.0], D=[0.1, 0.2, 0.3], qa_ref0=[0.2, 0.9, -0.5], **kwargs)
    nu = 3 * len(c.inputs)
    rng = np.random.default_rng(5)
    x, u = c.x0 + rng.uniform(-0.2, 0.2, c.n_states), rng.uniform(-0.3, 0.3, nu)
    u[1:3] = [0.6, 0.2]                        # inside a cell of the grid, away from its lines
    u[3:6] += c.x0[6:9] if c.n_states == 9 else 0.0

    def f(z):
        out, dx = _call(c, z[:c.n_states], z[c.n_states:])
        return np.concatenate([out, dx])

    A = np.zeros((3 + c.n_states, c.n_states + nu))
    _controller_jacobian(0.0, x, c.d0, u, c.p, A)
    np.testing.assert_allclose(A, jacobian_fd(f, np.concatenate([x, u])), rtol=1e-6, atol=1e-6)


def test_a_schedule_has_no_c_fragment_and_says_so():
    c = JointController("c", schedule_q2=[0.0], schedule_q3=[0.0], gain_table=np.ones((1, 1, 3, 3)).tolist())
    with pytest.raises(ExportError, match="parameter 'gain_table': a gain schedule has no C fragment"):
        c.c_code()
