"""The Co-Simulation master's macro steps in one compiled call, where every pass can be the
compiled pass (cosim.fmi.passes: compiled CS FMUs, the native part compiled between the
nodes, Gauss-Seidel, outputs at the ends) with a fixed communication step, no step control,
and under an implicit scheme every FMU iterating (its state got and set).

Per macro step it does what cosim.fmi.master.macro_step and cosim.fmi.schemes do, in the
same arithmetic: the snapshot (native states, signals, a kept Rosenbrock Jacobian, each
FMU's state through fmi2GetFMUstate / fmi3GetFMUState), the extrapolation (explicit, fixed
point) or Newton's quadratic start, the passes (passes.run_pass), the residual and its
acceptance (schemes.FIRST), the fixed point's relaxed guess or Newton's update with its
finite-difference Jacobian (further passes, kept and refreshed by the same rule), then the
grid rows inside the step, the outputs at the communication point and its row, and the
members' histories (the last three points, in arrays). It counts the statistics the
Python loop counts.

It returns to Python (STEP: Python runs the next macro step, from the same state, with its
own passes, errors, halving and warnings) before a step with a native sample hit or time
event inside or at its end, and at a step whose pass bails or fails or that does not
converge (that step rolled back first); every BUDGET steps, when its rows are full (ROOM),
and at a row not finite.
"""
import ctypes

import numpy as np
from numba import carray, njit

from cosim import program as pg
from cosim import rk45
from cosim.overflow import OVERFLOW
from cosim.pointers import int_pointer

from . import costep, hits
from . import kernel as mk
from .driven import ROWS
from .errors import FMUError
from .members import NODES
from .passes import BAIL, CALLS, JACS, OK, ROWS_OUT, STEPS, run_pass
from .schemes import FIRST, Explicit, FixedPoint, Newton

DONE, ROOM, STEP, NOT_FINITE, LOST = range(5)
EXPLICIT, FIXED_POINT, NEWTON = range(3)
T, T_END, H, H0, H_LAST, PAUSE, RTOL, ATOL, TOL, RELAX, RESIDUAL, H_J = range(12)  # fstate
(SCHEME, MAX_IT, N_HIST, GRID_POS, N_ROWS, HAS_GRID, HAVE_J, KEEP_R,          # istate
 MACRO, PASSES, ROLLBACKS, NFEV, NJEV, NSTEPS) = range(14)
BUDGET = 1 << 14                                      # macro steps per call
STEP_ROWS = (NODES.size - 1) * ROWS + 1               # rows a step may record, at most


@njit(cache=True)
def _extrapolated(C, Ht, Hy, nh, degree, z_ptr, t):
    """C = each member's output polynomial through its last degree + 1 points (cosim.fmi.
    members._poly, in powers of s - t)."""
    C[:] = 0.0
    for k in range(degree.size):
        m = min(degree[k] + 1, nh)
        j = nh - m
        for i in range(z_ptr[k], z_ptr[k + 1]):
            c0, c1, c2 = Hy[j, i], 0.0, 0.0
            if m > 1:
                a, b = Ht[j] - t, Ht[j + 1] - t
                fab = (Hy[j + 1, i] - Hy[j, i]) / (b - a)
                c0 -= fab * a
                c1 = fab
                if m > 2:
                    fbc = (Hy[j + 2, i] - Hy[j + 1, i]) / (Ht[j + 2] - Ht[j + 1])
                    fabc = (fbc - fab) / (Ht[j + 2] - Ht[j])
                    c0 += fabc * a * b
                    c1 -= fabc * (a + b)
                    c2 = fabc
            C[0, i], C[1, i], C[2, i] = c0, c1, c2


@njit(cache=True)
def _start(guess, Ht, Hy, nh, t1):
    """Newton's first guess (cosim.fmi.master.start): Lagrange through the last points."""
    for j in range(nh):
        w = 1.0
        for i in range(nh):
            if Ht[i] != Ht[j]:
                w *= (t1 - Ht[i]) / (Ht[j] - Ht[i])
        if j == 0:
            guess[:] = w * Hy[0]
        else:
            guess += w * Hy[j]


@njit(cache=True)
def _residual(a, b, ck, atol, tol):
    """(max |a - b|, max |a - b| / (atol + tol |.|)) over ck (cosim.fmi.master.residual)."""
    r, s = 0.0, 0.0
    for i in ck:
        d = abs(a[i] - b[i])
        r = max(r, d)
        s = max(s, d / (atol + tol * max(abs(a[i]), abs(b[i]))))
    return r, s


@njit(cache=True)
def _pass(t, h, guess, own, C, z, x, x0, S0, R0, piv0, keep_R, h_last0, pos0, hist, prog, buf,
          S, grid, has_grid, work, fmu, acc):
    """One compiled pass from the step's snapshot; its counts into acc where it is OK."""
    hist_t, hist_y, n_pts, u0, z_ptr, idx, tolp = hist
    W, method, R, piv, scratch, times, states, node_x, node_S, counts, last_h = work
    cells, slots, dirty, interp, feed, in_index, in_ptr = fmu
    x[:] = x0
    S[:] = S0
    if keep_R:
        R[:] = R0
        piv[:] = piv0
    code = run_pass(t, h, x, h_last0, C, own, idx, guess, hist_t, hist_y, n_pts, u0, z_ptr, tolp,
                    prog, buf, S, grid, pos0, has_grid, W, method, R, piv, scratch, times, states,
                    node_x, node_S, cells, slots, dirty, interp, feed, in_index, in_ptr, z, counts,
                    last_h)
    if code != BAIL:
        dirty[:] = True
    if code == OK:
        acc[PASSES] += 1
        acc[NFEV] += counts[CALLS]
        acc[NJEV] += counts[JACS]
        acc[NSTEPS] += counts[STEPS]
    return code


@njit(cache=True)
def _release(cells, slots, free_fn, slot_addr):
    for k in range(cells.size):
        if slots[k] != 0:
            cell = carray(int_pointer(cells[k]), costep.CELL_SIZE)
            mk.ccall(free_fn[k], (cell[mk.COMPONENT], slot_addr[k]))
            slots[k] = 0


@njit(cache=True)
def run_macro(fstate, istate, x, degree, Ht, Hy, Hu, ck, coupled, J, A, zout, prog, buf, S, grid,
              log_index, hist, work, fmu, get_fn, free_fn, slot_addr, out_times, out_rows,
              budget):
    """Macro steps from fstate[T] (x changed in place, the members' last points in Ht, Hy,
    Hu, istate[N_HIST] of them; Newton's J, A kept); rows into out_times/out_rows from
    istate[N_ROWS]; zout: the outputs at the last communication point. Returns a code."""
    hist_t, hist_y, n_pts, u0, z_ptr, idx, tolp = hist
    W, method, R, piv, scratch, times, states, node_x, node_S, counts, last_h = work
    cells, slots, dirty, interp, feed, in_index, in_ptr = fmu
    t, t_end, h, h0, h_last = fstate[T], fstate[T_END], fstate[H], fstate[H0], fstate[H_LAST]
    scheme, max_it, nh = istate[SCHEME], istate[MAX_IT], istate[N_HIST]
    pos, n, has_grid, keep_R = istate[GRID_POS], istate[N_ROWS], istate[HAS_GRID] != 0, \
        istate[KEEP_R] != 0
    atol, tol, relax = fstate[ATOL], fstate[TOL], fstate[RELAX]
    delta = max(1e-7, np.sqrt(fstate[RTOL]))
    nz, nm, nc, ng, cap = idx.size, cells.size, ck.size, grid.size, out_times.size
    x0, S0, R0, piv0 = np.empty(x.size), np.empty(S.size), R.copy(), piv.copy()
    J0, A0, Jn = J.copy(), A.copy(), np.empty_like(J)
    C, z, zj, guess, pred = (np.zeros((4, nz)), np.empty(nz), np.empty(nz), np.empty(nz),
                             np.empty(nz))
    acc = np.zeros(14, dtype=np.int64)
    done, code = 0, DONE
    while t < t_end - 1e-12 * max(1.0, t_end):
        h = min(h, t_end - t)
        if t_end - t - h < 1e-3 * h:
            h = t_end - t
        t1 = t + h
        if t1 + 1e-12 * max(1.0, t1) >= fstate[PAUSE]:
            code = STEP
            break
        if done >= budget or n + STEP_ROWS > cap:
            code = ROOM
            break
        x0[:] = x                                             # the snapshot
        S0[:] = S
        if keep_R:
            R0[:] = R
            piv0[:] = piv
        J0[:] = J
        A0[:] = A
        have_J0, h_J0 = istate[HAVE_J], fstate[H_J]
        for k in range(nm):                                   # the history the passes see
            n_pts[k] = m = min(max(degree[k], 1), nh)
            for j in range(m):
                hist_t[k, j] = Ht[nh - m + j]
                hist_y[j, z_ptr[k]:z_ptr[k + 1]] = Hy[nh - m + j, z_ptr[k]:z_ptr[k + 1]]
        u0[:] = Hu[nh - 1]
        got = True
        for k in range(nm):
            cell = carray(int_pointer(cells[k]), costep.CELL_SIZE)
            if get_fn[k] != 0 and mk.ccall(get_fn[k], (cell[mk.COMPONENT],
                                                       slot_addr[k])) >= mk._ERROR:
                got, slots[k] = False, 0
        dirty[:] = False
        acc[:] = 0
        if not got:
            _release(cells, slots, free_fn, slot_addr)
            code = STEP
            break
        ok, converged, residual = True, False, 0.0
        if scheme == EXPLICIT:
            _extrapolated(C, Ht, Hy, nh, degree, z_ptr, t)
            for i in range(nz):
                pred[i] = C[0, i] + h * (C[1, i] + h * C[2, i])
            ok = _pass(t, h, pred, False, C, z, x, x0, S0, R0, piv0, keep_R, h_last, pos, hist,
                       prog, buf, S, grid, has_grid, work, fmu, acc) == OK
            for i in range(nz):
                if coupled[i]:
                    residual = max(residual, abs(z[i] - pred[i]))
            converged = True
        else:
            if scheme == NEWTON:
                _start(guess, Ht, Hy, nh, t1)
            else:
                _extrapolated(C, Ht, Hy, nh, degree, z_ptr, t)
                for i in range(nz):
                    guess[i] = C[0, i] + h * (C[1, i] + h * C[2, i])
            for it in range(max_it):
                if it:
                    acc[ROLLBACKS] += 1
                if _pass(t, h, guess, True, C, z, x, x0, S0, R0, piv0, keep_R, h_last, pos,
                         hist, prog, buf, S, grid, has_grid, work, fmu, acc) != OK:
                    ok = False
                    break
                residual, scaled = _residual(z, guess, ck, atol, tol)
                if scaled <= (FIRST if scheme == NEWTON and it == 0 and max_it > 1 else 1.0):
                    converged = True
                    break
                if scheme == FIXED_POINT:
                    guess += relax * (z - guess)
                    continue
                if istate[HAVE_J] == 0 or abs(h - fstate[H_J]) > 0.25 * h or it >= 2:
                    for col in range(nc):                     # the Jacobian's columns
                        j = ck[col]
                        g = guess.copy()
                        dj = delta * max(1.0, abs(g[j]))
                        g[j] += dj
                        acc[ROLLBACKS] += 1
                        if _pass(t, h, g, True, C, zj, x, x0, S0, R0, piv0, keep_R, h_last, pos,
                                 hist, prog, buf, S, grid, has_grid, work, fmu, acc) != OK:
                            ok = False
                            break
                        for r in range(nc):
                            Jn[r, col] = (zj[ck[r]] - z[ck[r]]) / dj
                    if not ok:
                        break
                    J[:] = Jn
                    A[:] = Jn - np.eye(nc)
                    istate[HAVE_J], fstate[H_J] = 1, h
                step = np.linalg.solve(A, (guess - z)[ck])
                new = z.copy()
                for r in range(nc):
                    new[ck[r]] = guess[ck[r]] + step[r]
                guess[:] = new
        if not (ok and converged):                             # rolled back: Python's step
            lost = False
            for k in range(nm):
                if dirty[k] and (slots[k] == 0 or costep.set_state(
                        carray(int_pointer(cells[k]), costep.CELL_SIZE), slots[k]) != costep.OK):
                    lost = True
            _release(cells, slots, free_fn, slot_addr)
            x[:] = x0
            S[:] = S0
            if keep_R:
                R[:] = R0
                piv[:] = piv0
            J[:] = J0
            A[:] = A0
            istate[HAVE_J], fstate[H_J] = have_J0, h_J0
            code = LOST if lost else STEP
            break
        _release(cells, slots, free_fn, slot_addr)             # accepted
        for q in range(MACRO, NSTEPS + 1):
            istate[q] += acc[q]
        istate[MACRO] += 1
        fstate[RESIDUAL] = max(fstate[RESIDUAL], residual)
        h_last = last_h[0]
        bad = False
        for r in range(counts[ROWS_OUT]):                       # the grid rows inside the step
            rk45.drive_at(times[r], (S, idx, C, t))
            pg.outputs(times[r], states[r], prog, buf)
            n += 1
            if has_grid:
                pos += 1
            if not hits._row(S, log_index, out_times, out_rows, n - 1, times[r], OVERFLOW):
                bad = True
                break
        if not bad:                                             # the communication point
            S[:] = node_S[NODES.size - 2]
            for i in range(nz):
                S[idx[i]] = z[i]
            pg.outputs(t1, x, prog, buf)
            if not has_grid or (pos < ng and abs(grid[pos] - t1) <= 1e-12):
                if has_grid:
                    pos += 1
                n += 1
                bad = not hits._row(S, log_index, out_times, out_rows, n - 1, t1, OVERFLOW)
        if nh == 3:                                             # remember the point
            for j in range(2):
                Ht[j] = Ht[j + 1]
                Hy[j] = Hy[j + 1]
                Hu[j] = Hu[j + 1]
        else:
            nh += 1
        Ht[nh - 1] = t1
        Hy[nh - 1] = z
        for i in range(in_index.size):
            Hu[nh - 1, i] = S[in_index[i]]
        zout[:] = z
        t = t1
        h = min(h0, 2 * h)
        done += 1
        if bad:
            code = NOT_FINITE
            break
    fstate[T], fstate[H], fstate[H_LAST] = t, h, h_last
    istate[N_HIST], istate[GRID_POS], istate[N_ROWS] = nh, pos, n
    return code


def _state_calls(member):
    """(get, free) FMU state function addresses of the member's running instance (0, 0: it
    cannot get and set its state)."""
    if not member.restorable:
        return [0, 0]
    block = member.block
    fns, v = block._running().fmu._functions, f"fmi{block.fmi}"
    names = ("GetFMUstate", "FreeFMUstate") if block.fmi == 2 else ("GetFMUState", "FreeFMUState")
    return [ctypes.cast(fns[v + name], ctypes.c_void_p).value for name in names]


class MacroLoop:
    """The compiled macro steps of one MasterRun (see `usable`); counts: the macro steps
    it ran (result.info["macro_loop"])."""

    CAP = 32 * STEP_ROWS                                  # rows per call

    def __init__(self, run):
        self.master, cp = run, run.compiled
        members = run.members
        self.scheme = {Explicit: EXPLICIT, FixedPoint: FIXED_POINT, Newton: NEWTON}[
            type(run.scheme)]
        self.ck = np.flatnonzero(run.checked).astype(np.int64)
        self.coupled = np.ascontiguousarray(run.coupled, dtype=np.bool_)
        self.degree = np.array([m.degree for m in members], dtype=np.int64)
        nz, nu, nc = run.idx.size, cp.in_index.size, self.ck.size
        self.Ht, self.Hy, self.Hu = np.zeros(3), np.zeros((3, nz)), np.zeros((3, nu))
        self.J, self.A, self.zout = np.zeros((nc, nc)), np.zeros((nc, nc)), np.zeros(nz)
        self.slots = np.zeros(len(members), dtype=np.int64)
        self.slot_addr = self.slots.ctypes.data + 8 * np.arange(len(members), dtype=np.int64)
        self.hist = (np.zeros((len(members), 2)), np.zeros((2, nz)),
                     np.zeros(len(members), dtype=np.int64), np.zeros(nu), cp.z_ptr,
                     run.driven.idx, cp.tol)
        self.ran = 0

    @staticmethod
    def usable(run):
        """True when the run's macro steps can run here (see the module doc)."""
        scheme = type(run.scheme)
        return (run.compiled is not None and not run.cp.step_control
                and scheme in (Explicit, FixedPoint, Newton)
                and (scheme is Explicit or all(m.iterates for m in run.members)))

    def run(self, t, x, h):
        """Compiled macro steps from (t, x), h the next step: (t, x, h) where Python takes
        the next step (or the run ends)."""
        run = self.master
        if run.method != run.driven.method or (run.method == "RK45" and not run.h_last):
            return t, x, h
        pause = min([run.next_hit(e) for e in run.native] +
                    [e.block.next_time_event(t) for e in run.time_events] + [np.inf])
        if pause <= t + 1.5 * h:
            return t, x, h
        members, cp, d = run.members, run.compiled, run.driven
        nh = len(members[0].history)
        for j in range(nh):
            self.Ht[j] = members[0].history[-nh + j][0]
            for m, lo, hi in zip(members, cp.z_ptr[:-1], cp.z_ptr[1:]):
                self.Hy[j, lo:hi] = m.history[-nh + j][1]
            self.Hu[j] = np.concatenate([m.history[-nh + j][2] for m in members] + [np.zeros(0)])
        newton = run.scheme if self.scheme == NEWTON else None
        have_J = newton is not None and newton.J is not None
        if have_J:
            self.J[:], self.A[:] = newton.J, newton.A
        fstate = np.array([t, run.t_end, h, run.h0, run.h_last or np.inf, pause, run.rtol, run.atol,
                           run.tol, run.cp.relaxation, run.stats["coupling_residual"],
                           newton.h_J if have_J else 0.0])
        istate = np.array([self.scheme, run.cp.max_iterations, nh, run.grid_pos, 0,
                           run.grid is not None, have_J, d.method == "ROS34PW2"] + [0] * 6,
                          dtype=np.int64)
        calls = np.array([_state_calls(m) for m in members], dtype=np.int64)
        get_fn, free_fn = calls[:, 0].copy(), calls[:, 1].copy()
        x = np.array(x, dtype=float)
        for m in members:
            m.block._cs.cell[costep.NO_SET_PRIOR] = 0
        work = (*d.args(), cp.times, cp.states, cp.node_x, cp.node_S, cp.counts, cp.last_h)
        fmu = (cp.cells, self.slots, cp.dirty, cp.interp, cp.feed, cp.in_index, cp.in_ptr)
        index = np.ascontiguousarray(run.log_index, dtype=np.int64)
        code = ROOM
        while code == ROOM:
            times, rows = run.rows.space(self.CAP)
            istate[N_ROWS] = 0
            try:
                code = run_macro(fstate, istate, x, self.degree, self.Ht, self.Hy, self.Hu,
                                 self.ck, self.coupled, self.J, self.A, self.zout,
                                 run.plan.fused.prog, run.plan.fused.B, run.plan.S, d.grid,
                                 index, self.hist, work, fmu, get_fn, free_fn, self.slot_addr,
                                 times, rows, BUDGET)
            finally:            # also on Ctrl-C, raised as the call returns: the rows it filled
                run.rows.commit(int(istate[N_ROWS]))
            steps = self._back(fstate, istate, newton)
            if code == NOT_FINITE:
                n = int(istate[N_ROWS])
                run._not_finite(times[n - 1], rows[n - 1])
            if code == LOST:
                self._lost(float(fstate[T]), float(fstate[H]))
            if code == ROOM and not steps:
                break
        return float(fstate[T]), x, float(fstate[H])

    def _lost(self, t, h):
        """A step that failed where an FMU cannot be set back: the failed call's FMUError."""
        for m in self.master.members:
            if m.block._cs.cell[mk.FAILED]:
                m.block._cs.finish(m.block._running(), t, h, costep.FAILED, master=True)
        raise FMUError(f"an FMU's state could not be set back (setFMUstate) where the compiled "
                       f"macro loop rolled back the step from t = {t:.6g} s")

    def _back(self, fstate, istate, newton):
        """The run's state from the loop's (statistics, histories, Newton's Jacobian)."""
        run, cp = self.master, self.master.compiled
        steps, passes = int(istate[MACRO]), int(istate[PASSES])
        if steps == 0:
            return 0
        self.ran += steps
        run.stats["macro_steps"] += steps
        run.stats["coupling_iterations"] += passes
        run.stats["rollbacks"] += int(istate[ROLLBACKS])
        run.stats["coupling_residual"] = float(fstate[RESIDUAL])
        cp.ran += passes
        cp._at = None
        run.driven.counts["compiled"] += (NODES.size - 1) * passes
        run.steps += int(istate[NSTEPS])
        run._tally(int(istate[NFEV]), int(istate[NJEV]))
        istate[MACRO:] = 0
        run.grid_pos, run.h_last = int(istate[GRID_POS]), float(fstate[H_LAST])
        nh = int(istate[N_HIST])
        for m, lo, hi, a, b in zip(run.members, cp.z_ptr[:-1], cp.z_ptr[1:], cp.in_ptr[:-1],
                                   cp.in_ptr[1:]):
            m.history = [(float(self.Ht[j]), self.Hy[j, lo:hi].copy(), self.Hu[j, a:b].copy())
                         for j in range(nh)]
            m.block._y = self.zout[lo:hi].copy()
        if newton is not None and istate[HAVE_J]:
            newton.J, newton.A, newton.h_J = self.J.copy(), self.A.copy(), float(fstate[H_J])
        run.hold(float(fstate[T]), self.zout.copy())
        return steps
