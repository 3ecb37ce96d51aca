"""SUNDIALS CVODE over the fused program: the libraries fmpy ships (SUNDIALS 7), set up
through ctypes, with numba @cfunc callbacks for the right-hand side, the Jacobian and the
zero crossings, so that CVODE's inner loop calls no Python.

The callbacks get the address of an int64 context (user_data): the fused program's
(cosim.program.context, time held at its left limit), then the table of the zero-crossing
blocks. A crossing row: its states' [start, stop) in x, its indicators' [start, stop) in
z, the address and size of its input indices into B, the address of its gathered inputs
and of its kernel parameters (cosim.fmi.kernel: the cell). Indicators no row computes
(a time event's) keep the value held in the context's z array.
"""
import ctypes
import functools
import weakref

import numpy as np
from numba import carray, cfunc, njit, types

from . import program as pg
from .fmi.kernel import me_event_indicators
from .pointers import float_pointer, int_pointer

# the context past cosim.program's: the crossing table, held indicators, outputs first
(ROWS_AT, N_ROWS, HOLD_AT, N_Z, OUTPUTS_FIRST) = range(pg.T_LEFT + 1, pg.T_LEFT + 6)
CONTEXT_SIZE = OUTPUTS_FIRST + 1
X0, X1, Z0, Z1, U_INDEX, N_U, U_AT, P_AT, ROW_WIDTH = range(9)
BDF = 2                                             # CV_BDF
_ERROR_NAMES = {-1: "too much work (mxstep steps before t_stop)", -2: "too much accuracy requested",
                -3: "error test failed repeatedly or with |h| = hmin",
                -4: "corrector convergence failed repeatedly or with |h| = hmin",
                -5: "the linear solver's setup failed", -6: "the linear solver's solve failed",
                -8: "the right-hand side failed unrecoverably",
                -9: "the right-hand side failed at the first call",
                -10: "the right-hand side failed repeatedly",
                -11: "the right-hand side failed unrecoverably",
                -12: "the zero-crossing function failed", -27: "t_stop is behind t"}


@njit(cache=True)
def _data(vector):
    """The data address of a serial N_Vector (content -> data, SUNDIALS 7's layout)."""
    return int_pointer(int_pointer(vector)[0])[2]


@njit(cache=True)
def _finite(a):
    for i in range(a.size):
        if not np.isfinite(a[i]):
            return False
    return True


@cfunc(types.int32(types.float64, types.int64, types.int64, types.int64), cache=True)
def rhs(t, y, ydot, user):
    """CVRhsFn: the derivatives; 1 (CVODE retries smaller) where one is not finite."""
    ctx = carray(int_pointer(user), CONTEXT_SIZE)
    prog, B, t_left = pg._arrays(ctx)
    n = prog[0, pg.N_STATES]
    dx = carray(float_pointer(_data(ydot)), n)
    pg.rhs_into(min(t, t_left), carray(float_pointer(_data(y)), n), prog, B, dx)
    return 0 if _finite(dx) else 1


@cfunc(types.int32(types.float64, types.int64, types.int64, types.int64, types.int64,
                   types.int64, types.int64, types.int64), cache=True)
def jacobian(t, y, fy, matrix, user, tmp1, tmp2, tmp3):
    """CVLsJacFn: the fused program's Jacobian into CVODE's dense (column-major) matrix."""
    ctx = carray(int_pointer(user), CONTEXT_SIZE)
    prog, B, t_left = pg._arrays(ctx)
    n = prog[0, pg.N_STATES]
    M = carray(float_pointer(ctx[pg.SCRATCH_AT]), prog[0, pg.SCRATCH])
    J = carray(float_pointer(ctx[pg.JAC_AT]), (n, n))
    pg.jacobian_into(min(t, t_left), carray(float_pointer(_data(y)), n), prog, B, M, J, False)
    out = carray(float_pointer(_data(matrix)), (n, n))     # the dense content's data: J^T
    for i in range(n):
        for j in range(n):
            out[j, i] = J[i, j]
    return 0 if _finite(J.ravel()) else 1


@njit(cache=True)
def gather(B, index_at, u_at, n):
    """An FMU's n inputs (the array at address u_at) from the signal buffer B at the indices
    at address index_at; returns them."""
    index = carray(int_pointer(index_at), n)
    u = carray(float_pointer(u_at), n)
    for i in range(n):
        u[i] = B[index[i]]
    return u


@njit(cache=True)
def crossings(t, x, ctx, z):
    """The zero crossings at (t, x) into z: the held values, then each row's indicators."""
    prog, B, t_left = pg._arrays(ctx)
    t = min(t, t_left)
    hold = carray(float_pointer(ctx[HOLD_AT]), ctx[N_Z])
    for i in range(z.size):
        z[i] = hold[i]
    if ctx[OUTPUTS_FIRST] != 0:
        pg.outputs(t, x, prog, B)
    table = carray(int_pointer(ctx[ROWS_AT]), (ctx[N_ROWS], ROW_WIDTH))
    for k in range(table.shape[0]):
        r = table[k]
        u = gather(B, r[U_INDEX], r[U_AT], r[N_U])
        me_event_indicators(t, x[r[X0]:r[X1]], u, carray(float_pointer(r[P_AT]), 1),
                            z[r[Z0]:r[Z1]])
    return _finite(z)


@cfunc(types.int32(types.float64, types.int64, types.int64, types.int64), cache=True)
def roots(t, y, gout, user):
    """CVRootFn: the zero crossings; -1 (CVODE stops) where one is not finite."""
    ctx = carray(int_pointer(user), CONTEXT_SIZE)
    prog = carray(int_pointer(ctx[pg.PROG]), (ctx[pg.PROG_ROWS], pg.WIDTH))
    x = carray(float_pointer(_data(y)), prog[0, pg.N_STATES])
    return 0 if crossings(t, x, ctx, carray(float_pointer(gout), ctx[N_Z])) else -1


@functools.lru_cache(maxsize=1)
def library():
    """The SUNDIALS libraries fmpy ships, with the prototypes used here (a _Library)."""
    from fmpy.sundials import libraries as lib         # fmpy checks SUNDIALS' major version 7
    return _Library(lib)


class _Library:
    def __init__(self, lib):
        P, D, I = ctypes.c_void_p, ctypes.c_double, ctypes.c_int
        I64 = ctypes.c_int64
        core, cv = lib.sundials_core, lib.sundials_cvode
        self.functions = {}
        for dll, name, res, args in (
                (core, "SUNContext_Create", I, [I, P]), (core, "SUNContext_Free", I, [P]),
                (core, "SUNContext_PushErrHandler", I, [P, P, P]),
                (core, "SUNContext_ClearErrHandlers", I, [P]),
                (lib.sundials_nvecserial, "N_VNew_Serial", P, [I64, P]),
                (core, "N_VDestroy", None, [P]),
                (lib.sundials_sunmatrixdense, "SUNDenseMatrix", P, [I64, I64, P]),
                (core, "SUNMatDestroy", None, [P]),
                (lib.sundials_sunlinsoldense, "SUNLinSol_Dense", P, [P, P, P]),
                (core, "SUNLinSolFree", I, [P]),
                (cv, "CVodeCreate", P, [I, P]), (cv, "CVodeInit", I, [P, P, D, P]),
                (cv, "CVodeReInit", I, [P, D, P]), (cv, "CVodeSStolerances", I, [P, D, D]),
                (cv, "CVodeRootInit", I, [P, I, P]),
                (cv, "CVodeSetLinearSolver", I, [P, P, P]), (cv, "CVodeSetJacFn", I, [P, P]),
                (cv, "CVodeSetUserData", I, [P, P]), (cv, "CVodeSetMaxStep", I, [P, D]),
                (cv, "CVodeSetStopTime", I, [P, D]),
                (cv, "CVodeSetNoInactiveRootWarn", I, [P]),
                (cv, "CVodeSetMaxHnilWarns", I, [P, I]),
                (cv, "CVodeGetNumSteps", I, [P, P]), (cv, "CVodeGetNumRhsEvals", I, [P, P]),
                (cv, "CVodeGetNumJacEvals", I, [P, P]), (cv, "CVodeFree", None, [P]),
                (cv, "CVode", I, [P, D, P, P, I]), (cv, "CVodeGetDky", I, [P, D, I, P]),
                (cv, "CVodeGetRootInfo", I, [P, P])):
            fn = dll[name]                 # its own function object: fmpy keeps its prototypes
            fn.restype, fn.argtypes = res, args
            setattr(self, name, fn)
            self.functions[name] = ctypes.cast(fn, ctypes.c_void_p).value


ERROR_HANDLER = ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                 ctypes.c_char_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)


class Solver:
    """One CVODE instance (BDF, Newton with a dense Jacobian: the plan's) over a
    fused plan of n states with the crossing rows given; freed with the object.

    x, dky: the data of its state and interpolation vectors; z: the held indicators the
    root function starts from; ctx: the callbacks' context; message: CVODE's last error."""

    def __init__(self, fused, n, rtol, atol, max_step, crossing_rows, n_z, outputs_first):
        lib = self.lib = library()
        self.n, self.n_z, self.message = n, n_z, ""
        ctx, self.z, self._keep = crossing_context(fused, n, crossing_rows, n_z, outputs_first)
        self.ctx = ctx
        self.sunctx = ctypes.c_void_p()
        self._check(lib.SUNContext_Create(0, ctypes.byref(self.sunctx)), "SUNContext_Create")
        self._handler = ERROR_HANDLER(self._error)
        lib.SUNContext_ClearErrHandlers(self.sunctx)          # no printing to stderr
        lib.SUNContext_PushErrHandler(self.sunctx, self._handler, None)
        self.y = lib.N_VNew_Serial(n, self.sunctx)
        self.ky = lib.N_VNew_Serial(n, self.sunctx)
        self.A = lib.SUNDenseMatrix(n, n, self.sunctx)
        self.LS = lib.SUNLinSol_Dense(self.y, self.A, self.sunctx)
        self.mem = lib.CVodeCreate(BDF, self.sunctx)
        self.x = _vector(self.y, n)
        self.dky = _vector(self.ky, n)
        weakref.finalize(self, _free, lib, self.mem, self.LS, self.A, self.y, self.ky,
                         self.sunctx)
        self._check(lib.CVodeInit(self.mem, rhs.address, 0.0, self.y), "CVodeInit")
        self._check(lib.CVodeSStolerances(self.mem, rtol, atol), "CVodeSStolerances")
        self._check(lib.CVodeSetUserData(self.mem, ctx.ctypes.data), "CVodeSetUserData")
        self._check(lib.CVodeSetLinearSolver(self.mem, self.LS, self.A), "CVodeSetLinearSolver")
        self._check(lib.CVodeSetJacFn(self.mem, jacobian.address), "CVodeSetJacFn")
        lib.CVodeSetMaxHnilWarns(self.mem, -1)       # t + h == t: the driver sees no progress
        if n_z:
            self._check(lib.CVodeRootInit(self.mem, n_z, roots.address), "CVodeRootInit")
            lib.CVodeSetNoInactiveRootWarn(self.mem)
        if np.isfinite(max_step):
            self._check(lib.CVodeSetMaxStep(self.mem, max_step), "CVodeSetMaxStep")

    def restart(self, t0, x0, t_stop, z_hold):
        """Start again at (t0, x0) towards t_stop (time held at its left limit inside), the
        indicators no row computes held at z_hold's values (CVODE estimates its first
        step: the last one before, taken at a higher order, can fail at order 1)."""
        lib = self.lib
        self.x[:] = x0
        if self.n_z:
            self.z[:self.n_z] = z_hold
        self.ctx.view(np.float64)[pg.T_LEFT] = np.nextafter(t_stop, -np.inf)
        self._check(lib.CVodeReInit(self.mem, t0, self.y), "CVodeReInit")
        self._check(lib.CVodeSetStopTime(self.mem, t_stop), "CVodeSetStopTime")

    def counts(self):
        """(steps, right-hand sides, Jacobians) since the last restart."""
        out = []
        for name in ("CVodeGetNumSteps", "CVodeGetNumRhsEvals", "CVodeGetNumJacEvals"):
            v = ctypes.c_long()
            getattr(self.lib, name)(self.mem, ctypes.byref(v))
            out.append(v.value)
        return tuple(out)

    def explain(self, flag):
        """CVODE's return flag and message, in words."""
        what = _ERROR_NAMES.get(flag, f"flag {flag}")
        return f"{what}: {self.message}" if self.message else what

    def _error(self, line, func, file, message, code, data, sunctx):
        self.message = (message or b"").decode(errors="replace").strip()

    def _check(self, flag, call):
        if flag:
            raise RuntimeError(f"CVODE: {call} failed ({self.explain(flag)})")


def crossing_context(fused, n, crossing_rows, n_z, outputs_first):
    """(ctx, z, arrays to keep alive): the callbacks' context over the fused plan (n states)
    and its crossing rows, z the held indicators (n_z of them) it points to."""
    base, dx, M, J = _arrays(fused, n)
    z = np.zeros(max(n_z, 1))
    rows = np.ascontiguousarray(crossing_rows, dtype=np.int64).reshape(-1, ROW_WIDTH)
    ctx = np.zeros(CONTEXT_SIZE, dtype=np.int64)
    ctx[:base.size] = base
    ctx[ROWS_AT], ctx[N_ROWS] = rows.ctypes.data, rows.shape[0]
    ctx[HOLD_AT], ctx[N_Z], ctx[OUTPUTS_FIRST] = z.ctypes.data, n_z, int(outputs_first)
    return ctx, z, [dx, M, J, rows, fused.prog, fused.B]


def _arrays(fused, n):
    """(the program context, dx, M, J) of the fused plan, J dense."""
    dx, M, J = np.empty(n), fused._scratch(), np.zeros((n, n))
    return pg.context(fused.prog, fused.B, dx, M, J, False, 0.0), dx, M, J


def _vector(v, n):
    return np.ctypeslib.as_array(ctypes.cast(ctypes.c_void_p(_data_address(v)),
                                             ctypes.POINTER(ctypes.c_double)), (n,))


def _data_address(v):
    content = ctypes.cast(ctypes.c_void_p(v), ctypes.POINTER(ctypes.c_void_p))[0]
    return ctypes.cast(ctypes.c_void_p(content), ctypes.POINTER(ctypes.c_void_p))[2]


def _free(lib, mem, LS, A, y, ky, sunctx):
    lib.CVodeFree(ctypes.byref(ctypes.c_void_p(mem)))
    lib.SUNLinSolFree(LS)
    lib.SUNMatDestroy(A)
    lib.N_VDestroy(y)
    lib.N_VDestroy(ky)
    lib.SUNContext_Free(ctypes.byref(sunctx))
