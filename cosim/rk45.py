"""scipy's RK45 (Dormand-Prince 5(4), scipy.integrate.RK45) in compiled code over a fused
program's right-hand side: the same tableau, error norm, step-size control and dense
output, its sums by the same BLAS products as scipy's (np.dot), so that an interval
integrated here gives scipy's steps bit for bit (the error estimate, a sum that cancels to
1e-13 of its terms, otherwise moves the next step by 1e-7) with no Python per step. The right-hand side holds time at t_left from there
on (the left limit of cosim.simulate)."""
import numpy as np
from numba import njit

from . import program as pg

C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1])
A = np.array([[0, 0, 0, 0, 0], [1 / 5, 0, 0, 0, 0], [3 / 40, 9 / 40, 0, 0, 0],
              [44 / 45, -56 / 15, 32 / 9, 0, 0],
              [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0],
              [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]])
B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408,
     701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])
SAFETY, MIN_FACTOR, MAX_FACTOR, EXPONENT = 0.9, 0.2, 10.0, -1 / 5
STAGES = 6
# work rows: K (7 stages), then y_new, the stage argument, the scaled error
K_ROWS, Y_NEW, ARG, ERR, WORK_ROWS = 7, 7, 8, 9, 10


@njit(cache=True)
def rhs(t, x, t_left, prog, buf, out, drive):
    """The program's derivatives at (min(t, t_left), x) into out.  drive = (S, idx, poly,
    t0): first S[idx] = the cubic poly (4, len(idx), in powers of t - t0) at min(t, t_left)
    (signals that follow a polynomial in time, cosim.fmi.driven; idx empty: none)."""
    t = min(t, t_left)
    drive_at(t, drive)
    pg.rhs_into(t, x, prog, buf, out)


@njit(cache=True)
def drive_at(t, drive):
    """The driven signals at t: S[idx] = the cubic (see rhs)."""
    S, idx, poly, t0 = drive
    dt = t - t0
    for i in range(idx.size):
        S[idx[i]] = poly[0, i] + dt * (poly[1, i] + dt * (poly[2, i] + dt * poly[3, i]))


@njit(cache=True)
def no_drive(S):
    """The drive of a program without driven signals (see rhs)."""
    return S, np.zeros(0, dtype=np.int64), np.zeros((4, 0)), 0.0


@njit(cache=True)
def step(t, y, h_abs, t_bound, max_step, rtol, atol, t_left, prog, buf, W, drive):
    """scipy's RK45._step_impl from (t, y) with W[0] = f(t, y): (accepted, t_new, next
    h_abs, right-hand sides evaluated); the new state in W[Y_NEW], its derivative in W[6]
    (and the step's stages in W[:7], for `dense`). Not accepted: the step got too small,
    or its error is not finite (the caller leaves such a step to scipy). drive: as rhs."""
    n = y.size
    min_step = 10 * abs(np.nextafter(t, np.inf) - t)
    if h_abs > max_step:
        h_abs = max_step
    elif h_abs < min_step:
        h_abs = min_step
    rejected, calls = False, 0
    while True:
        if h_abs < min_step:
            return False, t, h_abs, calls
        t_new = t + h_abs
        if t_new - t_bound > 0:
            t_new = t_bound
        h = t_new - t
        h_abs = abs(h)
        for s in range(1, STAGES):          # scipy's sums (np.dot: BLAS), bit for bit
            np.dot(W[:s].T, A[s, :s], W[ARG])
            for i in range(n):
                W[ARG, i] = y[i] + W[ARG, i] * h
            rhs(t + C[s] * h, W[ARG], t_left, prog, buf, W[s], drive)
        np.dot(W[:STAGES].T, B, W[Y_NEW])
        for i in range(n):
            W[Y_NEW, i] = y[i] + h * W[Y_NEW, i]
        rhs(t + h, W[Y_NEW], t_left, prog, buf, W[STAGES], drive)
        calls += STAGES
        np.dot(W[:K_ROWS].T, E, W[ERR])
        for i in range(n):
            W[ERR, i] = W[ERR, i] * h / (atol + max(abs(y[i]), abs(W[Y_NEW, i])) * rtol)
        error_norm = np.sqrt(np.dot(W[ERR], W[ERR])) / n ** 0.5
        if not np.isfinite(error_norm):               # scipy's steps on NaN: left to scipy
            return False, t, h_abs, calls
        if error_norm < 1:
            factor = MAX_FACTOR if error_norm == 0 else min(MAX_FACTOR,
                                                           SAFETY * error_norm ** EXPONENT)
            if rejected:
                factor = min(1.0, factor)
            return True, t_new, h_abs * factor, calls
        h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** EXPONENT)
        rejected = True


@njit(cache=True)
def dense(t, t_old, t_new, y_old, W, out):
    """The step's dense output (scipy's RkDenseOutput) at t into out."""
    h = t_new - t_old
    x = (t - t_old) / h
    p = np.empty(4)
    p[0] = x
    for k in range(1, 4):
        p[k] = p[k - 1] * x
    out[:] = h * np.dot(np.dot(W[:K_ROWS].T, P), p) + y_old     # scipy's products
