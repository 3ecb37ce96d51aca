"""The modes of a plan at a point and what they say about solvers: the |eigenvalues| of the
Jacobian (1/s) per strongly connected part, the fastest and the block owning it, the
stiffness ratio, the explicit methods' stability limits, and the message refusing an
explicit method on a stiff diagram."""
import functools

import numpy as np
from scipy import integrate, optimize, sparse
from scipy.sparse import csgraph

EXPLICIT = {"RK45": integrate.RK45, "RK23": integrate.RK23, "DOP853": integrate.DOP853}


def mode_sizes(plan, x0, t0=0.0):
    """|eigenvalues| (1/s) of the Jacobian at t0, sorted (empty when unknown): those of
    its strongly connected blocks, which are those of the whole matrix, so that independent
    parts cost no more than each alone. A fused plan remembers them for the values they were
    computed at (a run of the same plan from the same start needs no new ones)."""
    key = (t0, x0.tobytes(), plan.fused.values_key()) if plan.fused is not None else None
    if key is not None and plan.modes is not None and plan.modes[0] == key:
        return plan.modes[1]
    start = _start_jacobian(plan, x0, t0)
    if start is None:
        sizes = np.zeros(0)
    else:
        J, parts = start
        sizes = np.sort(np.concatenate([np.abs(np.linalg.eigvals(J[np.ix_(p, p)]))
                                        for p in parts]))
    if key is not None:
        plan.modes = key, sizes
    return sizes


def fastest_mode(sizes):
    """The largest of the sorted |eigenvalues| sizes (1/s); 0.0 when there are none."""
    return float(sizes[-1]) if sizes.size else 0.0


def _start_jacobian(plan, x0, t0=0.0):
    """d(rhs)/dx at t0 (the fused plan's exact one, else finite differences) and its
    strongly connected parts (index arrays), or None when it is too large or not finite."""
    n = plan.n_states
    if n > (4000 if plan.fused is not None else 400):
        return None
    if plan.fused is not None:
        J = plan.jacobian(t0, x0)
    else:
        f0 = plan.rhs(t0, x0).copy()
        J = np.empty((n, n))
        for j in range(n):
            step = 1e-7 * max(1.0, abs(x0[j]))
            xp = x0.copy()
            xp[j] += step
            J[:, j] = (plan.rhs(t0, xp) - f0) / step
        plan.rhs(t0, x0)
    if not np.all(np.isfinite(J)):
        return None
    if n <= 64:
        return J, [np.arange(n)]
    count, label = csgraph.connected_components(sparse.csr_matrix(J), directed=True,
                                                connection="strong")
    parts = [np.flatnonzero(label == k) for k in range(count)]
    if max(len(part) for part in parts) > 1000:      # eigenvalues cost O(n^3)
        return None
    return J, parts


def fastest_owner(plan, x0, t0=0.0):
    """The block owning the fastest mode at t = 0: the one of the state with the largest
    participation factor in it (|right x left eigenvector|)."""
    J, parts = _start_jacobian(plan, x0, t0)
    fastest, where = 0.0, 0
    for part in parts:
        values, vectors = np.linalg.eig(J[np.ix_(part, part)])
        i = int(np.argmax(np.abs(values)))
        if abs(values[i]) > fastest:
            try:
                share = np.abs(vectors[:, i] * np.linalg.inv(vectors)[i, :])
            except np.linalg.LinAlgError:     # defective: the right eigenvector alone
                share = np.abs(vectors[:, i])
            fastest, where = float(abs(values[i])), int(part[np.argmax(share)])
    return plan.state_owner[where]


def stiffness_ratio(sizes, t_end):
    """The fastest mode (sizes: the sorted |eigenvalues|, 1/s) over the slowest that the run
    must follow: the slowest of the other moving modes (above 1e-9 of the fastest), at least
    1/t_end (a mode alone against the run's duration); 1.0 when unknown."""
    if not sizes.size or sizes[-1] <= 0.0:
        return 1.0
    others = sizes[:-1][sizes[:-1] > 1e-9 * sizes[-1]]
    slowest = max(float(others.min()) if others.size else 0.0, 1.0 / t_end)
    return float(sizes[-1]) / slowest


@functools.lru_cache(maxsize=None)
def stability_limit(method):
    """Stability interval of an explicit method on the negative real axis: a step h is
    stable for a mode lambda only while h |lambda| stays below it (3.31 for RK45, 2.51 for
    RK23, 6.39 for DOP853), from scipy's Butcher tableau."""
    cls = EXPLICIT[method]
    s = cls.n_stages
    A = np.zeros((s, s))
    A[:, :cls.A.shape[1]] = cls.A[:s]

    def growth(r):            # |R(-r)| - 1, R(z) = 1 + z b (I - z A)^-1 1
        return abs(1.0 - r * cls.B @ np.linalg.solve(np.eye(s) + r * A, np.ones(s))) - 1.0
    r = 0.01
    while growth(r + 0.01) <= 0.0:
        r += 0.01
    return optimize.brentq(growth, r, r + 0.01)


def explicit_refusal(method, lam, t_end, block):
    """Why an explicit method is refused on a diagram with fastest mode lam (1/s, mostly in
    `block`) over t_end (s): the steps its stability limit alone forces, what to use instead."""
    steps = lam * t_end / stability_limit(method)
    return (f"solver {method} on a stiff diagram (fastest mode {lam:.3g} 1/s in block "
            f"'{block}' over {t_end:g} s: "
            f"at least {steps:.2g} steps at the stability limit of {method}, "
            f"{steps * EXPLICIT[method].n_stages:.2g} right-hand sides): use LSODA, BDF or Radau, "
            f"or solver = \"auto\" (force_solver = true runs it anyway)")
