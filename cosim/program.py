"""The fused plan's interpreter: numba functions compiled once for every plan, which run a
plan's program (a table of int64 operations) over its flat arrays.

The arrays: x states; B the plan's buffer (its discrete states d, signals S, kernel
parameters P and gathered inputs W, one after the other); dx the derivatives; M the
Jacobian's scratch (block partials, chained rows); J the Jacobian. All are C-contiguous
float64: the program reads them through their data pointers (no views, so no reference
counting per operation) and calls the kernels through their C entry points
(cosim.kernels), so a new plan compiles nothing. The functions fill the arrays they are
given and return nothing (returning an array costs numba a boxing per call).

A row of the program is [op, operands...]; row 0 is the header. Offsets are into B unless
said. Operands by op:
    COPY   dst, src, n                                     B[dst:dst+n] = B[src:src+n]
    OUT    entry, x0, x1 (in x), d0, d1, u0, u1, p0, p1, y0, y1    a block's outputs
    DER    the same, y0, y1 in dx                          its derivatives
    JAC    the same, a (in M), rows, cols                  its partials A (kernel)
    DIFF   output entry, the same, a, ny, nx, derivative entry   A by forward differences
    STATES a, a cols, r0, r1, nx, x offset, cols, out (in M)   out[:, x offset..] += A[r0:r1, :nx]
    CHAIN  a, a cols, r0, r1, c0, n, src, cols, out, lo, hi (in M)
                 out += A[r0:r1, c0:c0+n] D, D the n rows of cols at src (non-zero in lo:hi)
    PUT    f (in M), rows, cols, r0, c0                    J[r0.., c0..] = F (dense or banded)
"""
import numpy as np
from numba import carray, njit

from .kernels import call_matrix, call_vector
from .pointers import F8, axpy, copy_floats, float_pointer, int_pointer, zero_floats

WIDTH = 16                      # operands per row
OUTPUTS, STATE_OUTPUTS, DERIVATIVES, JACOBIAN = 0, 2, 4, 6   # header: [start, stop) of sections
N_STATES, SCRATCH, LOWER, UPPER = 8, 9, 10, 11               # header: sizes, band (ml, mu)
COPY, OUT, DER, JAC, DIFF, STATES, CHAIN, PUT = range(1, 9)
STEP = 1.49e-8                  # relative step of forward differences (sqrt of eps)


@njit(cache=True)
def _address(a):
    """The data pointer of a C-contiguous array (ValueError for any other layout)."""
    if not a.flags.c_contiguous:
        raise ValueError("the fused program takes C-contiguous arrays")
    return np.int64(a.ctypes.data)


@njit(cache=True)
def _call(prog, k, t, xp, bp, out, matrix=False):
    """Row k's kernel on its states, discrete states, inputs and parameters: an OUT or DER
    row into the array at address out, or (matrix) a JAC row's partials into it."""
    x0, d0, u0, p0 = prog[k, 2], prog[k, 4], prog[k, 6], prog[k, 8]
    if matrix:
        call_matrix(prog[k, 1], t, xp + F8 * x0, prog[k, 3] - x0, bp + F8 * d0,
                    prog[k, 5] - d0, bp + F8 * u0, prog[k, 7] - u0, bp + F8 * p0,
                    prog[k, 9] - p0, out + F8 * prog[k, 10], prog[k, 11], prog[k, 12])
    else:
        call_vector(prog[k, 1], t, xp + F8 * x0, prog[k, 3] - x0, bp + F8 * d0,
                    prog[k, 5] - d0, bp + F8 * u0, prog[k, 7] - u0, bp + F8 * p0,
                    prog[k, 9] - p0, out + F8 * prog[k, 10], prog[k, 11] - prog[k, 10])


@njit(cache=True)
def _run(prog, start, stop, t, x, B, dx):
    """Rows start..stop (COPY, OUT, DER) of the program (run-time bounds: one compile for
    every section)."""
    _run_at(prog, start, stop, t, _address(x), _address(B), _address(dx))


@njit(cache=True)
def _run_at(prog, start, stop, t, xp, bp, fp):
    """_run over the addresses of x, B and dx."""
    for k in range(start, stop):
        op = prog[k, 0]
        if op == COPY:
            copy_floats(bp + F8 * prog[k, 1], bp + F8 * prog[k, 2], prog[k, 3])
        elif op == OUT:
            _call(prog, k, t, xp, bp, bp)
        else:
            _call(prog, k, t, xp, bp, fp)


@njit(cache=True)
def _run_jacobian(prog, start, stop, t, x, B, M, J, banded):
    """Rows start..stop (COPY, JAC, DIFF, STATES, CHAIN, PUT) of the program."""
    mu, width = prog[0, UPPER], J.shape[1]
    xp, bp, mp, jp = _address(x), _address(B), _address(M), _address(J)
    for k in range(start, stop):
        op = prog[k, 0]
        if op == COPY:
            copy_floats(bp + F8 * prog[k, 1], bp + F8 * prog[k, 2], prog[k, 3])
        elif op == JAC:
            _call(prog, k, t, xp, bp, mp, True)
        elif op == DIFF:
            _difference(prog, k, t, x, B, M)
        elif op == STATES:
            a, a_cols, r0, r1, nx, xoff, cols, out = prog[k, 1], prog[k, 2], prog[k, 3], \
                prog[k, 4], prog[k, 5], prog[k, 6], prog[k, 7], prog[k, 8]
            for i in range(r1 - r0):
                axpy(1.0, mp + F8 * (a + (r0 + i) * a_cols), mp + F8 * (out + i * cols + xoff),
                      nx)
        elif op == CHAIN:
            a, a_cols, r0, r1, c0, n, src = prog[k, 1], prog[k, 2], prog[k, 3], prog[k, 4], \
                prog[k, 5], prog[k, 6], prog[k, 7]
            cols, out, lo, hi = prog[k, 8], prog[k, 9], prog[k, 10], prog[k, 11]
            for i in range(r1 - r0):
                row, dst = a + (r0 + i) * a_cols + c0, mp + F8 * (out + i * cols + lo)
                for q in range(n):
                    v = M[row + q]
                    if v != 0.0:
                        axpy(v, mp + F8 * (src + q * cols + lo), dst, hi - lo)
        elif op == PUT:
            f, rows, cols, r0, c0 = prog[k, 1], prog[k, 2], prog[k, 3], prog[k, 4], prog[k, 5]
            for i in range(rows):
                src = f + i * cols
                if banded:
                    for c in range(cols):
                        J[r0 + i - c0 - c + mu, c0 + c] = M[src + c]
                else:
                    copy_floats(jp + F8 * ((r0 + i) * width + c0), mp + F8 * src, cols)


@njit(cache=True)
def _difference(prog, k, t, x, B, M):
    """A = d[outputs; derivatives]/d[states, inputs] of one block (row k, a DIFF row), by
    forward differences."""
    out_entry, a, ny, nx, der_entry = prog[k, 1], prog[k, 10], prog[k, 11], prog[k, 12], \
        prog[k, 13]
    xb, ub = x[prog[k, 2]:prog[k, 3]].copy(), B[prog[k, 6]:prog[k, 7]].copy()
    d0, p0 = prog[k, 4], prog[k, 8]
    nd, n_p, nu = prog[k, 5] - d0, prog[k, 9] - p0, ub.size
    bp = _address(B)
    dp, pp = bp + F8 * d0, bp + F8 * p0
    cols = nx + nu
    y0, y1, f0, f1 = np.empty(ny), np.empty(ny), np.empty(nx), np.empty(nx)
    for j in range(-1, cols):
        h = 0.0
        if 0 <= j < nx:
            h = STEP * max(1.0, abs(xb[j]))
            xb[j] += h
        elif j >= nx:
            h = STEP * max(1.0, abs(ub[j - nx]))
            ub[j - nx] += h
        xp, up = _address(xb), _address(ub)
        y, f = (y0, f0) if j < 0 else (y1, f1)
        if ny:
            call_vector(out_entry, t, xp, nx, dp, nd, up, nu, pp, n_p, _address(y), ny)
        if nx:
            call_vector(der_entry, t, xp, nx, dp, nd, up, nu, pp, n_p, _address(f), nx)
        if j < 0:
            continue
        for i in range(ny):
            M[a + i * cols + j] = (y1[i] - y0[i]) / h
        for i in range(nx):
            M[a + (ny + i) * cols + j] = (f1[i] - f0[i]) / h
        if j < nx:
            xb[j] = x[prog[k, 2] + j]
        else:
            ub[j - nx] = B[prog[k, 6] + j - nx]


@njit(cache=True)
def outputs(t, x, prog, B):
    """Every continuous block's outputs at (t, x) into S."""
    _run(prog, prog[0, OUTPUTS], prog[0, OUTPUTS + 1], t, x, B, B)


@njit(cache=True)
def rhs_into(t, x, prog, B, dx):
    """dx/dt at (t, x) into dx: the outputs the derivatives need, then the derivatives."""
    _run(prog, prog[0, STATE_OUTPUTS], prog[0, STATE_OUTPUTS + 1], t, x, B, dx)
    derivatives_into(t, x, prog, B, dx)


@njit(cache=True)
def rhs_at(t, xp, prog, B, fp):
    """rhs_into with x and dx given by address (n float64 each, n the program's states): a
    solver's rows of one work array, no views."""
    bp = _address(B)
    _run_at(prog, prog[0, STATE_OUTPUTS], prog[0, STATE_OUTPUTS + 1], t, xp, bp, bp)
    _run_at(prog, prog[0, DERIVATIVES], prog[0, DERIVATIVES + 1], t, xp, bp, fp)


@njit(cache=True)
def derivatives_into(t, x, prog, B, dx):
    """dx/dt at (t, x) into dx where B holds the outputs at (t, x) already (`outputs` at the
    same t, x and inputs): rhs_into less the outputs."""
    _run(prog, prog[0, DERIVATIVES], prog[0, DERIVATIVES + 1], t, x, B, dx)


@njit(cache=True)
def jacobian_into(t, x, prog, B, M, J, banded):
    """d(rhs)/dx at (t, x) into J: n x n, or in LAPACK's band storage J[i - j + mu, j];
    M: the scratch (prog's header says its size)."""
    zero_floats(_address(J), J.size)
    zero_floats(_address(M), M.size)
    _run(prog, prog[0, STATE_OUTPUTS], prog[0, STATE_OUTPUTS + 1], t, x, B, B)
    _run_jacobian(prog, prog[0, JACOBIAN], prog[0, JACOBIAN + 1], t, x, B, M, J, banded)


# The solvers' callbacks take (t, x, context): a context is an int64 array of the addresses
# and sizes of the arrays they use, and the left limit of time (its float64 bits), so that
# numba unboxes three arguments per call, not eight (each costs about 0.09 us).
PROG, PROG_ROWS, BUFFER, BUFFER_SIZE, DX, SCRATCH_AT, JAC_AT, JAC_ROWS, BANDED, T_LEFT = range(10)


def context(prog, B, dx, M, J, banded, t_left):
    """The context of rhs_left and jacobian_left over these arrays (C-contiguous; the caller
    keeps them alive while it is used)."""
    ctx = np.empty(T_LEFT + 1, dtype=np.int64)
    _fill_context(ctx, prog, B, dx, M, J, banded, t_left)
    return ctx


@njit(cache=True)
def _fill_context(ctx, prog, B, dx, M, J, banded, t_left):
    ctx[PROG], ctx[PROG_ROWS] = _address(prog), prog.shape[0]
    ctx[BUFFER], ctx[BUFFER_SIZE] = _address(B), B.size
    ctx[DX], ctx[SCRATCH_AT], ctx[JAC_AT], ctx[JAC_ROWS] = _address(dx), _address(M), \
        _address(J), J.shape[0]
    ctx[BANDED] = 1 if banded else 0
    ctx.view(np.float64)[T_LEFT] = t_left


@njit(cache=True)
def _arrays(ctx):
    """(prog, B, t_left) of a context."""
    prog = carray(int_pointer(ctx[PROG]), (ctx[PROG_ROWS], WIDTH))
    return prog, carray(float_pointer(ctx[BUFFER]), ctx[BUFFER_SIZE]), ctx.view(np.float64)[T_LEFT]


@njit(cache=True)
def rhs_left(t, x, ctx):
    """rhs_into the context's dx with time held at its t_left from there on (a left limit)."""
    prog, B, t_left = _arrays(ctx)
    dx = carray(float_pointer(ctx[DX]), prog[0, N_STATES])
    rhs_into(min(t, t_left), x, prog, B, dx)


@njit(cache=True)
def jacobian_left(t, x, ctx):
    """jacobian_into the context's J with time held at its t_left from there on."""
    prog, B, t_left = _arrays(ctx)
    M = carray(float_pointer(ctx[SCRATCH_AT]), prog[0, SCRATCH])
    J = carray(float_pointer(ctx[JAC_AT]), (ctx[JAC_ROWS], prog[0, N_STATES]))
    jacobian_into(min(t, t_left), x, prog, B, M, J, ctx[BANDED] != 0)


@njit(cache=True)
def same_values(a, b):
    """Whether the 1-D float64 arrays a and b hold the same values (read up to the first
    difference, no temporaries: P is read again before every run)."""
    if a.size != b.size:
        return False
    for i in range(a.size):
        if a[i] != b[i]:
            return False
    return True


@njit(cache=True)
def output_rows(times, X, prog, B, index, rows):
    """rows[k] = B[index] after the outputs at each (times[k], X[k])."""
    for k in range(times.size):
        outputs(times[k], X[k], prog, B)
        for j in range(index.size):
            rows[k, j] = B[index[j]]
