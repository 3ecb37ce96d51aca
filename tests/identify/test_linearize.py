import numpy as np
import pytest

from cosim.identify.linearize import jacobian_fd, linearize

G, L, M, B_DAMP = 9.81, 0.7, 1.3, 0.2


def pendulum(x, u):
    """Damped pendulum: x = [angle (rad), rate (rad/s)], u = [torque (N.m)]."""
    theta, omega = x
    return np.array([omega, (u[0] - B_DAMP * omega - M * G * L * np.sin(theta)) / (M * L ** 2)])


def pendulum_jacobian(x, u):
    theta = x[0]
    A = np.array([[0.0, 1.0], [-G / L * np.cos(theta), -B_DAMP / (M * L ** 2)]])
    B = np.array([[0.0], [1.0 / (M * L ** 2)]])
    return A, B


@pytest.mark.parametrize("theta0", [0.0, 0.4, np.pi / 2, np.pi, 2.5])
def test_finite_differences_equal_the_analytic_jacobian_of_a_pendulum(theta0):
    x0, u0 = np.array([theta0, 0.3]), np.array([M * G * L * np.sin(theta0)])
    sys = linearize(pendulum, x0, u0)
    A, B = pendulum_jacobian(x0, u0)
    np.testing.assert_allclose(sys.A, A, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(sys.B, B, rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal(sys.C, np.eye(2))


def test_analytic_jacobian_is_used_when_given_and_output_map_is_linearized():
    x0, u0 = np.array([np.pi, 0.0]), np.array([0.0])
    calls = []

    def jac(x, u):
        calls.append(x)
        return pendulum_jacobian(x, u)

    sys = linearize(pendulum, x0, u0, g=lambda x, u: np.array([L * np.sin(x[0])]), jacobian=jac,
                    inputs=["tau"], outputs=["tip_x"])
    assert len(calls) == 1
    np.testing.assert_allclose(sys.C, [[L * np.cos(np.pi), 0.0]], atol=1e-9)
    np.testing.assert_allclose(sys.D, [[0.0]], atol=1e-12)
    # upside-down: one unstable pole sqrt(g/L) (up to damping)
    assert np.max(sys.poles().real) > 0.9 * np.sqrt(G / L)
    assert sys.input_labels == ["tau"] and sys.output_labels == ["tip_x"]


def test_step_scales_with_the_variable():
    # at |z| = 1e6 a fixed step of 6e-6 would drown in rounding; the relative step does not
    J = jacobian_fd(lambda z: np.array([z[0] ** 2]), np.array([1e6]))
    assert J[0, 0] == pytest.approx(2e6, rel=1e-9)
