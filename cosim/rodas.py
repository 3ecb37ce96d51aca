"""Rodas3 (Sandu et al. 1997, as in KPP), a one-step L-stable Rosenbrock method of order 3
with an embedded order 2, in compiled code over a fused program's right-hand side and its
exact Jacobian (cosim.program), with the step-size control of cosim.rosw (its LU helpers and
work rows are shared with it). One step costs one Jacobian, one LU factorization, three
right-hand sides and one more for df/dt; it restarts for free (no history), so a run that
stops every communication step loses nothing. Time is held at t_left from there on (the
left limit of cosim.simulate)."""
import numpy as np
from numba import njit

from . import program as pg
from . import rk45

STAGES, GAMMA, ORDER_ERROR = 4, 0.5, 3.0
FAC_MIN, FAC_MAX, FAC_SAFE, FAC_REJECT = 0.2, 6.0, 0.9, 0.1
A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.0, 1.0]])
C = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [1.0, -1.0, 0.0], [1.0, -1.0, -8.0 / 3.0]])
NEW_F = np.array([False, False, True, True])
M = np.array([2.0, 0.0, 1.0, 1.0])
E = np.array([0.0, 0.0, 0.0, 1.0])
ALPHA = np.array([0.0, 0.0, 1.0, 1.0])
GAMMAS = np.array([0.5, 1.5, 0.0, 0.0])
SQRT_EPS = 1.4901161193847656e-08
# work rows past J (n rows) and the LU matrix (n rows): the stages, then these
F0, FCN, DFDT, Y_NEW, Y_ERR, TMP, EXTRA_ROWS = range(STAGES, STAGES + 7)


def work(n):
    """The work array of `step` for n states (and its pivots)."""
    return np.zeros((2 * n + EXTRA_ROWS, n)), np.zeros(n, dtype=np.int64)


@njit(cache=True)
def rhs(t, x, t_left, prog, buf, out):
    """The program's derivatives at (min(t, t_left), x) into out."""
    pg.rhs_into(min(t, t_left), x, prog, buf, out)


@njit(cache=True)
def _lu_factor(a, piv):
    """LU with partial pivoting of a, in place; False where it is singular."""
    n = a.shape[0]
    for k in range(n):
        p, big = k, abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                p, big = i, abs(a[i, k])
        if big == 0.0:
            return False
        piv[k] = p
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        for i in range(k + 1, n):
            lik = a[i, k] / a[k, k]
            a[i, k] = lik
            if lik != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= lik * a[k, j]
    return True


@njit(cache=True)
def _lu_solve(lu, piv, b):
    n = b.size
    for k in range(n):
        if piv[k] != k:
            b[k], b[piv[k]] = b[piv[k]], b[k]
    for i in range(n):    # the sums in a register, the factors' zeros skipped (a block
        acc = b[i]        # diagram's matrix is sparse: 47 of 225 in the joint step's)
        for j in range(i):
            f = lu[i, j]
            if f != 0.0:
                acc -= f * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            f = lu[i, j]
            if f != 0.0:
                acc -= f * b[j]
        b[i] = acc / lu[i, i]


@njit(cache=True)
def combine(y, W, M, E, rtol, atol):
    """W[Y_NEW] = y + sum_s M_s W[s], a Rosenbrock step's new state from its stages W[s];
    returns the RMS over the states of sum_s E_s W[s] (the error estimate) scaled by
    atol + rtol max(|y|, |y_new|)."""
    n, err = y.size, 0.0
    for i in range(n):
        acc, e = y[i], 0.0
        for s in range(M.size):
            acc += M[s] * W[s, i]
            e += E[s] * W[s, i]
        W[Y_NEW, i] = acc
        scale = atol + rtol * max(abs(y[i]), abs(acc))
        err += (e / scale) ** 2
    return np.sqrt(err / n) if n else 0.0


@njit(cache=True)
def step(t, y, h, t_bound, rtol, atol, t_left, prog, buf, scratch, R, piv, drive):
    """One accepted Rodas3 step from (t, y) of at most h (s) towards t_bound, with
    R[2n + F0] = f(t, y): (accepted, t_new, next h, right-hand sides evaluated); the new
    state in R[2n + Y_NEW]. Not accepted: the step got too small, the iteration matrix is
    singular or the values are not finite (the caller leaves the interval to scipy).
    drive: signals that follow a polynomial in time (cosim.rk45.rhs; no_drive: none)."""
    n = y.size
    J, LU, W = R[:n], R[n:2 * n], R[2 * n:]
    rk45.drive_at(min(t, t_left), drive)
    pg.jacobian_into(min(t, t_left), y, prog, buf, scratch, J, False)
    dt = SQRT_EPS * max(1.0, abs(t))
    rk45.rhs(t + dt, y, t_left, prog, buf, W[TMP], drive)
    for i in range(n):
        W[DFDT, i] = (W[TMP, i] - W[F0, i]) / dt
    calls = 1
    span = t_bound - t
    hh, proposal, rejected = min(h, span), h, False
    while True:
        last = t + hh >= t_bound or t_bound - (t + hh) < 1e-12 * abs(t_bound)
        if last:
            hh = span
        if hh < 1e-14 * max(1.0, abs(t)):
            return False, t, hh, calls
        ghinv = 1.0 / (GAMMA * hh)
        for i in range(n):
            for j in range(n):
                LU[i, j] = -J[i, j]
            LU[i, i] += ghinv
        if not _lu_factor(LU, piv):
            return False, t, hh, calls
        for s in range(STAGES):
            K = W[s]
            if s == 0:
                for i in range(n):
                    W[FCN, i] = W[F0, i]
            elif NEW_F[s]:
                for i in range(n):
                    acc = y[i]
                    for j in range(s):
                        acc += A[s, j] * W[j, i]
                    W[Y_NEW, i] = acc
                rk45.rhs(t + ALPHA[s] * hh, W[Y_NEW], t_left, prog, buf, W[FCN], drive)
                calls += 1
            for i in range(n):
                acc = W[FCN, i] + hh * GAMMAS[s] * W[DFDT, i]
                for j in range(s):
                    acc += C[s, j] / hh * W[j, i]
                K[i] = acc
            _lu_solve(LU, piv, K)
        err = combine(y, W, M, E, rtol, atol)
        if not np.isfinite(err):
            return False, t, hh, calls
        fac = FAC_SAFE / err ** (1.0 / ORDER_ERROR) if err > 0.0 else FAC_MAX
        fac = min(FAC_MAX, max(FAC_MIN, fac))
        if err <= 1.0:
            if rejected:
                fac = min(fac, 1.0)
            t_new = t_bound if last else t + hh
            return True, t_new, max(proposal, hh * fac) if last else hh * fac, calls
        hh *= FAC_REJECT if rejected else fac
        rejected = True


