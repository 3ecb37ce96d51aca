"""The fused plan's interpreter: numba functions compiled once for every plan, which run a
plan's program (a table of int64 operations) over its flat arrays.

The arrays: x states; B the plan's buffer (its discrete states d, signals S, kernel
parameters P and gathered inputs W, one after the other); M the Jacobian's scratch (block
partials, chained rows); J the Jacobian. Kernels are called through their C entry points
(cosim.kernels), so a new plan compiles nothing. The solvers' inner loop (odeint) gets
rhs_left and jacobian_left, which fill buffers they are given (returning a new array would
cost numba a boxing per call).

A row of the program is [op, operands...]; row 0 is the header. Offsets are into B unless
said. Operands by op:
    COPY   dst, src, n                                     B[dst:dst+n] = B[src:src+n]
    OUT    entry, x0, x1 (in x), d0, d1, u0, u1, p0, p1, y0, y1    a block's outputs
    DER    the same, y0, y1 in dx                          its derivatives
    JAC    the same, a (in M), rows, cols                  its partials A (kernel)
    DIFF   output entry, the same, a, ny, nx, derivative entry   A by forward differences
    ROWS   dst, dst row, src, src row, n, cols (in M)      copy rows of one matrix into another
    CHAIN  a, a cols, r0, r1, nx, x offset, du, nu, cols, out (in M)   out += A[r0:r1] through DU
    PUT    f (in M), rows, cols, r0, c0                    J[r0.., c0..] = F (dense or banded)
"""
import numpy as np
from numba import njit

from .kernels import call_matrix, call_vector

WIDTH = 16                      # operands per row
OUTPUTS, STATE_OUTPUTS, DERIVATIVES, JACOBIAN = 0, 2, 4, 6   # header: [start, stop) of sections
N_STATES, SCRATCH, LOWER, UPPER = 8, 9, 10, 11               # header: sizes, band (ml, mu)
COPY, OUT, DER, JAC, DIFF, ROWS, CHAIN, PUT = range(1, 9)
STEP = 1.49e-8                  # relative step of forward differences (sqrt of eps)


@njit(cache=True)
def _run(prog, start, stop, t, x, B, dx, M, J, banded):
    """Rows start..stop of the program (run-time bounds: one compile for every section)."""
    mu = prog[0, UPPER]
    for k in range(start, stop):
        r = prog[k]
        op = r[0]
        if op == COPY:
            for i in range(r[3]):
                B[r[1] + i] = B[r[2] + i]
        elif op <= DIFF:
            xs, ds, us, ps = x[r[2]:r[3]], B[r[4]:r[5]], B[r[6]:r[7]], B[r[8]:r[9]]
            if op == OUT:
                call_vector(r[1], t, xs, ds, us, ps, B[r[10]:r[11]])
            elif op == DER:
                call_vector(r[1], t, xs, ds, us, ps, dx[r[10]:r[11]])
            elif op == JAC:
                call_matrix(r[1], t, xs, ds, us, ps, M[r[10]:r[10] + r[11] * r[12]], r[11], r[12])
            else:
                _difference(r, t, xs, ds, us, ps, M)
        elif op == ROWS:
            cols = r[6]
            for i in range(r[5] * cols):
                M[r[1] + r[2] * cols + i] = M[r[3] + r[4] * cols + i]
        elif op == CHAIN:
            a, a_cols, r0, r1, nx, xoff = r[1], r[2], r[3], r[4], r[5], r[6]
            du, nu, cols, out = r[7], r[8], r[9], r[10]
            for i in range(r1 - r0):
                row = a + (r0 + i) * a_cols
                for q in range(nu):
                    v = M[row + nx + q]
                    if v != 0.0:
                        for c in range(cols):
                            M[out + i * cols + c] += v * M[du + q * cols + c]
                for q in range(nx):
                    M[out + i * cols + xoff + q] += M[row + q]
        elif op == PUT:
            f, rows, cols, r0, c0 = r[1], r[2], r[3], r[4], r[5]
            for i in range(rows):
                for c in range(cols):
                    if banded:
                        J[r0 + i - c0 - c + mu, c0 + c] = M[f + i * cols + c]
                    else:
                        J[r0 + i, c0 + c] = M[f + i * cols + c]


@njit(cache=True)
def _difference(r, t, xs, ds, us, ps, M):
    """A = d[outputs; derivatives]/d[states, inputs] of one block, by forward differences."""
    out_entry, a, ny, nx, der_entry = r[1], r[10], r[11], r[12], r[13]
    nu = us.size
    cols = nx + nu
    xb, ub = xs.copy(), us.copy()
    y0, y1, f0, f1 = np.empty(ny), np.empty(ny), np.empty(nx), np.empty(nx)
    if ny:
        call_vector(out_entry, t, xb, ds, ub, ps, y0)
    if nx:
        call_vector(der_entry, t, xb, ds, ub, ps, f0)
    for j in range(cols):
        if j < nx:
            h = STEP * max(1.0, abs(xb[j]))
            xb[j] += h
        else:
            h = STEP * max(1.0, abs(ub[j - nx]))
            ub[j - nx] += h
        if ny:
            call_vector(out_entry, t, xb, ds, ub, ps, y1)
            for i in range(ny):
                M[a + i * cols + j] = (y1[i] - y0[i]) / h
        if nx:
            call_vector(der_entry, t, xb, ds, ub, ps, f1)
            for i in range(nx):
                M[a + (ny + i) * cols + j] = (f1[i] - f0[i]) / h
        if j < nx:
            xb[j] = xs[j]
        else:
            ub[j - nx] = us[j - nx]


@njit(cache=True)
def _no(prog):
    """False, as a run-time value (a literal False would compile _run once more)."""
    return prog[0, 0] < 0


@njit(cache=True)
def outputs(t, x, prog, B):
    """Every continuous block's outputs at (t, x) into S."""
    h = prog[0]
    _run(prog, h[OUTPUTS], h[OUTPUTS + 1], t, x, B, np.empty(0), np.empty(0), np.empty((0, 0)),
         _no(prog))


@njit(cache=True)
def rhs_into(t, x, prog, B, dx):
    """dx/dt at (t, x) into dx: the outputs the derivatives need, then the derivatives."""
    h = prog[0]
    none, no, no_matrix = np.empty(0), _no(prog), np.empty((0, 0))
    _run(prog, h[STATE_OUTPUTS], h[STATE_OUTPUTS + 1], t, x, B, dx, none, no_matrix, no)
    _run(prog, h[DERIVATIVES], h[DERIVATIVES + 1], t, x, B, dx, none, no_matrix, no)
    return dx


@njit(cache=True)
def jacobian_into(t, x, prog, B, J, banded):
    """d(rhs)/dx at (t, x) into J: n x n, or in LAPACK's band storage J[i - j + mu, j]."""
    h = prog[0]
    J.fill(0.0)
    M = np.zeros(h[SCRATCH])
    none = np.empty(0)
    _run(prog, h[STATE_OUTPUTS], h[STATE_OUTPUTS + 1], t, x, B, none, M, J, banded)
    _run(prog, h[JACOBIAN], h[JACOBIAN + 1], t, x, B, none, M, J, banded)
    return J


@njit(cache=True)
def rhs_left(t, x, t_left, prog, B, dx, J, banded):
    """rhs_into dx with time held at t_left from there on (a left limit); the solvers pass
    this and jacobian_left the same arguments."""
    return rhs_into(min(t, t_left), x, prog, B, dx)


@njit(cache=True)
def jacobian_left(t, x, t_left, prog, B, dx, J, banded):
    """jacobian_into J with time held at t_left from there on."""
    return jacobian_into(min(t, t_left), x, prog, B, J, banded)


@njit(cache=True)
def output_rows(times, X, prog, B, index):
    """B[index] after the outputs at each (times[k], X[k]): (len(times), len(index))."""
    rows = np.empty((times.size, index.size))
    for k in range(times.size):
        outputs(times[k], X[k], prog, B)
        for j in range(index.size):
            rows[k, j] = B[index[j]]
    return rows
