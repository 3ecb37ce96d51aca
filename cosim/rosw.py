"""ROS34PW2 (Rang & Angermann 2005), a Rosenbrock-W method of order 3 with an embedded order 2,
stiffly accurate and L-stable with the exact Jacobian, in compiled code over a fused program's
right-hand side and its exact Jacobian (cosim.program): the method of the exported FMUs'
solver (fmus/templates/solver.c). A W-method keeps its order with any matrix in place of the
Jacobian, so the Jacobian and the LU factors are kept across steps and communication
intervals while the step size stays (a step cut at each 1 ms point: the common case), and a
new Jacobian is taken after a rejected step and every MAX_AGE steps; no df/dt (the matrix's
time column is zero). One step with kept factors costs four right-hand sides (f at the start
and three stages), one with new ones a Jacobian and an LU more. Time is held at t_left from
there on (the left limit of cosim.simulate)."""
import numpy as np
from numba import njit

from . import program as pg
from . import rk45
from . import rodas
from .pointers import F8
from .rodas import F0, FCN, TMP, Y_NEW, _lu_factor, combine

STAGES, GAMMA, ORDER_ERROR = 4, 0.435866521508459, 3.0
FAC_MIN, FAC_MAX, FAC_SAFE, FAC_REJECT = 0.2, 6.0, 0.9, 0.1
MAX_AGE = 20                      # steps a Jacobian is kept at most
SAME_STEP = 1e-9                  # relative: a step this close to the factored one keeps its LU
# the transformed tableau (Hairer & Wanner IV.7) of Rang & Angermann's alpha, Gamma, b, b^:
# (1/(GAMMA h) - W) K_s = f(t + ALPHA_s h, y + sum A_sj K_j) + sum C_sj / h K_j
A = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.4192173174557652, -0.25923221167296978, 0.0],
              [4.1847604823191613, -0.28519201735549599, 2.2942803602790423]])
C = np.array([[0.0, 0.0, 0.0], [-4.5885607205580836, 0.0, 0.0],
              [-4.1847604823191613, 0.28519201735549599, 0.0],
              [-6.3681792001283597, -6.7956209444668367, 2.8700986043310550]])
M = np.array([4.1847604823191613, -0.28519201735549599, 2.2942803602790423, 1.0])
E = np.array([0.27774994764796860, -1.4032398951759992, 1.7726301276675510, 0.5])
ALPHA = np.array([0.0, 0.87173304301691800, 0.73157995778885238, 1.0])
# the work's last 3 numbers: the step size the LU holds (s), the Jacobian's age (steps),
# whether one is kept
H_LU, AGE, KEPT = range(-3, 0)


METHODS = ("RK45", "Rodas3", "ROS34PW2")   # by index: the compiled loops' method, grid_step's
RODAS3 = METHODS.index("Rodas3")


def method_work(method, n):
    """(R, piv): the work of `grid_step` with one of METHODS over n states (RK45: none)."""
    return work(n) if method == "ROS34PW2" else rodas.work(n if method == "Rodas3" else 0)


def work(n):
    """The work array of `step` for n states (rows: J, LU, cosim.rodas's rows from its
    stages to TMP, then rows for the 3 numbers) and its pivots with the factors' pattern
    (_factor); no Jacobian kept."""
    return (np.zeros((2 * n + TMP + 1 + -(-3 // n), n)),
            np.zeros(3 * n + 2 + n * n, dtype=np.int64))


@njit(cache=True)
def _numbers(R):
    return R.reshape(R.size)


@njit(cache=True)
def forget(R):
    """Drop the kept Jacobian (the next step takes a new one)."""
    _numbers(R)[KEPT] = 0.0


@njit(cache=True)
def _jacobian(t, y, t_left, prog, buf, scratch, J, keep, drive):
    rk45.drive_at(min(t, t_left), drive)
    pg.jacobian_into(min(t, t_left), y, prog, buf, scratch, J, False)
    keep[KEPT], keep[AGE], keep[H_LU] = 1.0, 0.0, 0.0


@njit(cache=True)
def step(t, y, h, t_bound, rtol, atol, t_left, prog, buf, scratch, R, piv, drive):
    """One accepted step from (t, y) of at most h (s) towards t_bound, with
    R[2n + F0] = f(t, y): (accepted, t_new, next h, right-hand sides, Jacobians evaluated);
    the new state in R[2n + Y_NEW]. Not accepted: the step got too small, the iteration
    matrix is singular or the values are not finite (the caller leaves the interval to
    scipy). drive: signals that follow a polynomial in time (cosim.rk45.rhs; no_drive:
    none). The stages work on R's rows in place (indices and addresses, no views)."""
    n = y.size
    keep = _numbers(R)
    jacs, fresh = 0, False
    if keep[KEPT] == 0.0 or keep[AGE] >= MAX_AGE:
        _jacobian(t, y, t_left, prog, buf, scratch, R[:n], keep, drive)
        jacs, fresh = 1, True
    calls = 0
    span = t_bound - t
    hh, proposal, rejected = min(h, span), h, False
    w = 2 * n                                       # R's row of the first stage
    arg, fcn = pg._address(R) + F8 * n * (w + Y_NEW), pg._address(R) + F8 * n * (w + FCN)
    while True:
        last = t + hh >= t_bound or t_bound - (t + hh) < 1e-12 * abs(t_bound)
        if last:
            hh = span
        if hh < 1e-14 * max(1.0, abs(t)):
            return False, t, hh, calls, jacs
        if abs(hh - keep[H_LU]) > SAME_STEP * hh:
            ghinv = 1.0 / (GAMMA * hh)
            for i in range(n):
                for j in range(n):
                    R[n + i, j] = -R[i, j]
                R[n + i, i] += ghinv
            if not _factor(R[n:w], piv):
                keep[KEPT] = 0.0
                return False, t, hh, calls, jacs
            keep[H_LU] = hh
        scale = hh / keep[H_LU]          # factors at a step within rounding: W = J h_lu / hh
        for s in range(STAGES):
            k = w + s
            if s == 0:
                for i in range(n):
                    R[w + FCN, i] = R[w + F0, i]
            else:
                for i in range(n):
                    acc = y[i]
                    for j in range(s):
                        acc += A[s, j] * R[w + j, i]
                    R[w + Y_NEW, i] = acc
                tc = min(t + ALPHA[s] * hh, t_left)          # cosim.rk45.rhs's
                rk45.drive_at(tc, drive)
                pg.rhs_at(tc, arg, prog, buf, fcn)
                calls += 1
            for i in range(n):
                acc = R[w + FCN, i]
                for j in range(s):
                    acc += C[s, j] / hh * R[w + j, i]
                R[k, i] = acc
            _solve(R, k, piv)
            if scale != 1.0:
                for i in range(n):
                    R[k, i] *= scale
        err = combine(y, R[w:], M, E, rtol, atol)
        if not np.isfinite(err) and fresh:
            return False, t, hh, calls, jacs
        fac = FAC_SAFE / err ** (1.0 / ORDER_ERROR) if err > 0.0 else FAC_MAX
        fac = min(FAC_MAX, max(FAC_MIN, fac))
        if err <= 1.0:
            if rejected:
                fac = min(fac, 1.0)
            keep[AGE] += 1.0
            t_new = t_bound if last else t + hh
            return True, t_new, max(proposal, hh * fac) if last else hh * fac, calls, jacs
        if not fresh:                    # rejected with a kept Jacobian: a new one, same step
            _jacobian(t, y, t_left, prog, buf, scratch, R[:n], keep, drive)
            jacs, fresh = jacs + 1, True
            continue
        hh *= FAC_REJECT if rejected else fac
        rejected = True


@njit(cache=True)
def _factor(LU, piv):
    """cosim.rodas._lu_factor of LU, and the rows of the factors' non-zeros into piv past the
    pivots (for _solve): the start in piv of each row's columns of L (piv[n + i]; n + 1 of
    them), of U (piv[2n + 1 + i]; n + 1), then the columns."""
    if not _lu_factor(LU, piv):
        return False
    n = LU.shape[0]
    q = 3 * n + 2
    for part in range(2):
        ptr = n + part * (n + 1)
        for i in range(n):
            piv[ptr + i] = q
            lo, hi = (i + 1, n) if part else (0, i)
            for j in range(lo, hi):
                if LU[i, j] != 0.0:
                    piv[q] = j
                    q += 1
        piv[ptr + n] = q
    return True


@njit(cache=True)
def _solve(R, k, piv):
    """cosim.rodas._lu_solve with the factors in R[n:2n] (n = R's columns) on row k of R, in
    place, over the factors' non-zeros that _factor listed: the same products in the same
    order (the zeros it skips are _lu_solve's)."""
    n = R.shape[1]
    for i in range(n):
        p = piv[i]
        if p != i:
            R[k, i], R[k, p] = R[k, p], R[k, i]
    for i in range(n):
        acc = R[k, i]
        for q in range(piv[n + i], piv[n + i + 1]):
            j = piv[q]
            acc -= R[n + i, j] * R[k, j]
        R[k, i] = acc
    up = 2 * n + 1
    for i in range(n - 1, -1, -1):
        acc = R[k, i]
        for q in range(piv[up + i], piv[up + i + 1]):
            j = piv[q]
            acc -= R[n + i, j] * R[k, j]
        R[k, i] = acc / R[n + i, i]


@njit(cache=True)
def grid_step(method, t, y, h, t_stop, grid, pos, has_grid, rtol, atol, t_left, prog, buf,
              scratch, R, piv, drive):
    """One step of Rodas3 (method RODAS3) or this method from (t, y), of at most h (s), towards
    t_stop, ending at the grid point grid[pos] where that comes first (a Rosenbrock step has
    no dense output): (accepted, t_new, next h, right-hand sides, Jacobians), as `step`."""
    bound = t_stop
    if has_grid and pos < grid.size and t + 1e-12 * max(1.0, abs(t)) < grid[pos] < bound:
        bound = grid[pos]
    if method == RODAS3:
        ok, t_new, h_next, calls = rodas.step(t, y, h, bound, rtol, atol, t_left, prog, buf,
                                              scratch, R, piv, drive)
        return ok, t_new, h_next, calls, 1
    return step(t, y, h, bound, rtol, atol, t_left, prog, buf, scratch, R, piv, drive)
