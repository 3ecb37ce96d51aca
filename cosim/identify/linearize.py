"""Linearization of x' = f(x, u), y = g(x, u) at an operating point into a control.StateSpace.

Jacobians come from a given analytic function or from central finite
differences with the step h_i = eps^(1/3) * max(1, |z_i|) per variable, which
balances truncation error (O(h^2)) against rounding error (O(eps/h)).
"""

import numpy as np
import control

_STEP = np.finfo(float).eps ** (1.0 / 3.0)


def jacobian_fd(func, z):
    """Central-difference Jacobian d func / d z (rows: outputs of func, columns: entries of z)."""
    z = np.asarray(z, float)
    f0 = np.atleast_1d(func(z))
    J = np.empty((f0.size, z.size))
    for i in range(z.size):
        h = _STEP * max(1.0, abs(z[i]))
        up, down = z.copy(), z.copy()
        up[i] += h
        down[i] -= h
        J[:, i] = (np.atleast_1d(func(up)) - np.atleast_1d(func(down))) / (up[i] - down[i])
    return J


def linearize(f, x0, u0, g=None, jacobian=None, states=None, inputs=None, outputs=None):
    """StateSpace (A, B, C, D) of x' = f(x, u), y = g(x, u) around (x0, u0).

    f(x, u) -> x' and g(x, u) -> y take and return 1-D arrays; without g the
    output is the full state (C = I, D = 0). ``jacobian(x, u) -> (A, B)`` is
    used for f when given, instead of finite differences. The operating point
    need not be an equilibrium: the model is then of the deviations around the
    trajectory through it. ``states``, ``inputs``, ``outputs`` name the signals.
    """
    x0 = np.atleast_1d(np.asarray(x0, float))
    u0 = np.atleast_1d(np.asarray(u0, float))
    n = x0.size
    if jacobian is not None:
        A, B = (np.atleast_2d(np.asarray(m, float)) for m in jacobian(x0, u0))
    else:
        AB = jacobian_fd(lambda z: f(z[:n], z[n:]), np.concatenate([x0, u0]))
        A, B = AB[:, :n], AB[:, n:]
    if g is None:
        C, D = np.eye(n), np.zeros((n, u0.size))
    else:
        CD = jacobian_fd(lambda z: g(z[:n], z[n:]), np.concatenate([x0, u0]))
        C, D = CD[:, :n], CD[:, n:]
    kwargs = {key: value for key, value in (("states", states), ("inputs", inputs), ("outputs", outputs))
              if value is not None}
    return control.ss(A, B.reshape(n, u0.size), C, D, **kwargs)
