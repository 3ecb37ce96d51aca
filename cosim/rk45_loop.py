"""RK45 (the solver auto picks on a non-stiff plan) over one interval of cosim.simulate's
loop in compiled code, for a fused plan whose zero crossings and step hooks are all
compiled (FMUs on the compiled path, cosim.cvode_loop.reason): scipy's RK45 step for step
(cosim.rk45), started from the scipy solver Run._integrate made (its first step).

After each step the driver checks the states (cosim.overflow's bound) and the stall,
evaluates the zero crossings (cosim.cvode.crossings), fills the output grid from the
step's dense output (or the row of the step) and calls the step hooks through their
addresses (cosim.cvode_loop's). It returns to Python at the interval's end, a step event,
a failure, full rows, every BUDGET steps (an interrupt is seen there), and with the step
written back into the scipy solver at a zero crossing (Python locates and handles it as
on scipy's path) or at auto's stiffness look (10, 100, ... steps): Python does the rest
of that step as for scipy's steps. A step cosim.rk45 leaves to scipy (too small, an error
not finite) hands the rest of the interval to scipy's solver.
"""
import math

import numpy as np
from numba import njit
from scipy import integrate
from scipy.integrate import OdeSolution
from scipy.integrate._ivp.rk import RkDenseOutput

from . import cvode, rk45
from . import program as pg
from .cvode_loop import (BAD_ROW, DONE, GRID_POS, HAS_GRID, HOOK_FAILED, HOOKS, KIND, N_ROWS,
                         NOT_FINITE, PAUSE, PHASE, ROOM, SMALL, STALL_COUNT, STALL_FLOOR,
                         STALLED, STATUS, STEP, STEP_EVENT, TERMINATE, FILL, WHICH, Tables, _hooks,
                         _leading_bounded, _row, reason, terminated)
from .overflow import within

CROSSED, CHECK, BAIL = 11, 12, 13          # past cosim.cvode_loop's return codes
T, T_STOP, T_OLD, FLOOR, H_ABS, MAX_STEP, RTOL, ATOL = range(8)                 # fstate
STEPS, CHECK_AT, CALLS, HAS_Z = range(9, 13)      # istate, past cosim.cvode_loop's
RETURN, TAKEN, SCIPY = range(3)                   # what Loop.steps hands back
BUDGET = 1 << 14                                  # steps per call of the driver
ROWS_AT_ONCE = 4096
UP_TO = 64                                        # steps from a step's start to its crossing


@njit(cache=True)
def advance(ctx, x, x_old, W, z, z_new, grid, log_index, hooks, hooks_need_outputs, fstate,
            istate, times, rows):
    """Step from (fstate[T], x) (W[0]: the derivatives there, fstate[H_ABS] the step
    proposed) towards fstate[T_STOP], rows into times/rows from istate[N_ROWS], z the
    indicators' last signs; returns DONE, CROSSED, CHECK (istate[STEPS] reached
    istate[CHECK_AT]), ROOM, PAUSE, BAIL, NOT_FINITE, STALLED, BAD_ROW, STEP_EVENT,
    TERMINATE or HOOK_FAILED (cosim.cvode_loop's)."""
    prog, B, t_left = pg._arrays(ctx)
    drive = rk45.no_drive(B)
    t, t_stop, h_abs, floor = fstate[T], fstate[T_STOP], fstate[H_ABS], fstate[FLOOR]
    max_step, rtol, atol = fstate[MAX_STEP], fstate[RTOL], fstate[ATOL]
    pos, n, cap, ng = istate[GRID_POS], istate[N_ROWS], times.size, grid.size
    has_grid, has_z = istate[HAS_GRID] != 0, istate[HAS_Z] != 0
    phase, last = istate[PHASE], istate[KIND] != 0
    steps, small, calls, taken, nx = istate[STEPS], istate[SMALL], 0, 0, x.size
    code = DONE
    while True:
        if phase == STEP:
            if taken >= BUDGET:
                code = PAUSE
                break
            ok, t_new, h_next, c = rk45.step(t, x, h_abs, t_stop, max_step, rtol, atol, t_left,
                                             prog, B, W, drive)
            calls += c
            if not ok:
                code = BAIL
                break
            fstate[T_OLD] = t
            for i in range(nx):
                x_old[i] = x[i]
                x[i] = W[rk45.Y_NEW, i]
            h = t_new - t
            t, h_abs = t_new, h_next
            taken += 1
            if not within(x):
                code = NOT_FINITE
                break
            small = small + 1 if h < floor else 0
            if small > STALL_COUNT:
                code = STALLED
                break
            steps += 1
            last = t - t_stop >= 0 or t >= t_stop - 1e-12 * max(1.0, abs(t_stop))
            if steps == istate[CHECK_AT]:
                code = CHECK
                break
            if has_z:
                cvode.crossings(t, x, ctx, z_new)
                for i in range(z.size):
                    if (z[i] < 0 and z_new[i] >= 0) or (z[i] > 0 and z_new[i] <= 0):
                        code = CROSSED
                if code == CROSSED:
                    break
                for i in range(z.size):
                    if z_new[i] != 0.0:              # the last sign is remembered
                        z[i] = z_new[i]
            phase = FILL
        if phase == FILL:
            if has_grid:
                use_dense = pos < ng and grid[pos] <= t
                while pos < ng and (grid[pos] < t - 1e-12 or
                                    (not last and grid[pos] <= t + 1e-12)):
                    if n >= cap:
                        code = ROOM
                        break
                    if use_dense:
                        rk45.dense(grid[pos], fstate[T_OLD], t, x_old, W, W[rk45.ARG])
                    else:
                        W[rk45.ARG, :] = x
                    ok = _row(prog, B, grid[pos], W[rk45.ARG], log_index, times, rows, n)
                    n += 1
                    pos += 1
                    if not ok:
                        code = BAD_ROW
                        break
            elif not last:
                if n >= cap:
                    code = ROOM
                else:
                    ok = _row(prog, B, t, x, log_index, times, rows, n)
                    n += 1
                    if not ok:
                        code = BAD_ROW
            if code != DONE:
                break
            phase = HOOKS
        if hooks.shape[0]:
            if hooks_need_outputs:
                pg.outputs(min(t, t_left), x, prog, B)
            code = _hooks(t, x, B, hooks, istate)
            if code != DONE:
                break
        phase = STEP
        for i in range(nx):
            W[0, i] = W[rk45.STAGES, i]
        if last:
            break
    fstate[T], fstate[H_ABS] = t, h_abs
    istate[GRID_POS], istate[N_ROWS], istate[PHASE], istate[KIND] = pos, n, phase, last
    istate[STEPS], istate[SMALL], istate[CALLS] = steps, small, calls
    return code


@njit(cache=True)
def _indicators(s, t_old, t_new, x_old, W, ctx, x, z):
    """The zero crossings at s on the last step's dense output (x: its states there)."""
    rk45.dense(s, t_old, t_new, x_old, W, x)
    cvode.crossings(s, x, ctx, z)
    return z


@njit(cache=True)
def _steps_to(ctx, t, y, h_abs, t_bound, max_step, rtol, atol, W, times, ys, ks):
    """scipy's RK45 steps from (t, y) (W[0]: the derivatives there, h_abs the step proposed)
    to t_bound: how many (times, ys, ks: each step's start, states and stages), or -1 where
    cosim.rk45 leaves a step to scipy or they are more than ks holds."""
    prog, B, t_left = pg._arrays(ctx)
    drive = rk45.no_drive(B)
    times[0] = t
    for m in range(ks.shape[0]):
        ok, t, h_abs, _ = rk45.step(t, y, h_abs, t_bound, max_step, rtol, atol, t_left, prog,
                                    B, W, drive)
        if not ok:
            return -1
        ys[m] = y
        ks[m] = W[:rk45.STAGES + 1]
        y = W[rk45.Y_NEW].copy()
        times[m + 1] = t
        if t - t_bound >= 0:
            return m + 1
        W[0] = W[rk45.STAGES]
    return -1


def interval(run, method, solver, t_stop, bar):
    """The run's compiled RK45 loop started on this interval from scipy's solver, or None
    where it cannot run (the result's info says which path ran, and why)."""
    plan = run.plan
    if method != "RK45" or not plan.n_states or not (plan.n_zero_crossings or run.step_hooks):
        return None
    if run.rk45 is None:
        problem = reason(run) or ("a progress bar is shown" if bar is not None else "")
        run.rk45 = Loop(run) if not problem else problem
        run.info["rk45_steps"] = "compiled" if not problem else f"scipy's, from Python: {problem}"
    if isinstance(run.rk45, str):
        return None
    run.rk45.start(solver, t_stop)
    return run.rk45


class Loop:
    """RK45 over a run's plan in compiled code: the driver's tables, work and state."""

    def __init__(self, run):
        self.run, plan = run, run.plan
        self.tables = tables = Tables(run)
        self.n_z = nz = plan.n_zero_crossings
        self.ctx, z, self.keep = cvode.crossing_context(plan.fused, plan.n_states,
                                                         tables.crossing, nz,
                                                         tables.outputs_first)
        self.z, self.z_new = z[:nz], np.zeros(nz)      # the last signs: the held indicators
        n = plan.n_states
        self.x, self.x_old, self.W = np.zeros(n), np.zeros(n), np.zeros((rk45.WORK_ROWS, n))
        self.fstate, self.istate = np.zeros(8), np.zeros(13, dtype=np.int64)
        self.fstate[FLOOR] = STALL_FLOOR * max(1.0, abs(run.t_start), run.t_end)
        self.istate[HAS_GRID], self.istate[HAS_Z] = run.grid is not None, nz > 0

    def start(self, solver, t_stop):
        """An interval towards t_stop (time held at its left limit inside)."""
        self.ctx.view(np.float64)[pg.T_LEFT] = math.nextafter(t_stop, -math.inf)
        self.fstate[T_STOP] = t_stop
        self.istate[SMALL] = 0
        self.t_bound = solver.t_bound
        fstate = self.fstate               # as scipy took them (an rtol below 100 eps raised)
        fstate[MAX_STEP], fstate[RTOL], fstate[ATOL] = solver.max_step, solver.rtol, solver.atol

    def load(self, solver, z_prev):
        """The state to step from: scipy's solver's (t, y, f, h_abs), the run's steps and
        grid position, the indicators' last signs."""
        fstate, istate = self.fstate, self.istate
        fstate[T], fstate[H_ABS] = solver.t, solver.h_abs
        self.x[:], self.W[0] = solver.y, solver.f
        istate[PHASE], istate[KIND] = STEP, 0
        istate[STEPS], istate[GRID_POS] = self.run.steps, self.run.grid_pos
        if self.n_z:
            self.z[:] = z_prev

    def store(self, solver, taken):
        """Into scipy's solver: the state, and the step taken (for its dense output)."""
        t = float(self.fstate[T])
        solver.t, solver.y, solver.h_abs = t, self.x.copy(), float(self.fstate[H_ABS])
        solver.f = self.W[rk45.STAGES if taken else 0].copy()
        if taken:
            solver.t_old, solver.y_old = float(self.fstate[T_OLD]), self.x_old.copy()
            solver.h_previous = t - solver.t_old
            solver.K[:] = self.W[:rk45.STAGES + 1]
            solver.status = "finished" if t - self.t_bound >= 0 else "running"

    def steps(self, solver, z_prev, check):
        """Steps from scipy's solver's state on (check: auto's stiffness look is due at
        run.stiff_check steps): (RETURN, Run._integrate's (t, x, z, h, event), z),
        (TAKEN, (t_old, x_old), z): a step whose rest (from the stiffness look on) is
        Python's, written into the solver, or (SCIPY, None, z): scipy's solver goes on."""
        run = self.run
        self.load(solver, z_prev)
        self.istate[CHECK_AT] = run.stiff_check if check else -1
        code = self._advance(solver)
        z = self.z.copy() if self.n_z else None
        t, x = float(self.fstate[T]), self.x
        h = t - float(self.fstate[T_OLD])
        if code == DONE:
            return RETURN, (float(self.fstate[T_STOP]), x.copy(), z, h, False), z
        if code == STEP_EVENT:
            return RETURN, run._step_event(t, x.copy(), z, h), z
        if code in (TERMINATE, HOOK_FAILED):
            raise terminated(run, code, int(self.istate[WHICH]), int(self.istate[STATUS]), t)
        if code == NOT_FINITE:
            raise run._blown_up(t, x, self.x_old)
        if code == STALLED:
            raise run._stalled(t, x, int(self.istate[SMALL]), float(self.fstate[FLOOR]))
        self.store(solver, code != BAIL)
        if code == BAIL:
            return SCIPY, None, z
        return TAKEN, (float(self.fstate[T_OLD]), self.x_old.copy()), z

    def indicators(self, s):
        """The zero crossings at s on the dense output of the step handed back (TAKEN)."""
        return _indicators(s, float(self.fstate[T_OLD]), float(self.fstate[T]), self.x_old,
                           self.W, self.ctx, self.W[rk45.ARG], np.empty(self.n_z))

    def up_to(self, rhs, t_old, x_old, t_ev, options):
        """scipy's solve_ivp(rhs, (t_old, t_ev), x_old, RK45, options)'s dense output, its
        steps here, or None where they cannot all be."""
        solver = integrate.RK45(rhs, t_old, x_old, t_ev, **options)     # its first step
        W, n = np.zeros_like(self.W), x_old.size
        W[0] = solver.f
        times, ys, ks = np.zeros(UP_TO + 1), np.zeros((UP_TO, n)), np.zeros((UP_TO, 7, n))
        m = _steps_to(self.ctx, solver.t, solver.y.copy(), solver.h_abs, t_ev, solver.max_step,
                      solver.rtol, solver.atol, W, times, ys, ks)
        if m < 0:
            return None
        return OdeSolution(list(times[:m + 1]), [
            RkDenseOutput(times[k], times[k + 1], ys[k], ks[k].T.dot(integrate.RK45.P))
            for k in range(m)])

    def _advance(self, solver):
        """The driver until it returns other than for room or a pause; the rows it filled
        are the run's (a row not within bounds ends the run)."""
        run, t = self.run, self.tables
        while True:
            at, rows = run.rows.space(ROWS_AT_ONCE)
            self.istate[N_ROWS] = 0
            try:
                code = advance(self.ctx, self.x, self.x_old, self.W, self.z, self.z_new, t.grid,
                               t.log_index, t.hooks, t.hooks_need_outputs, self.fstate,
                               self.istate, at, rows)
            finally:                # the rows filled count, even under a Ctrl-C
                n = int(self.istate[N_ROWS])
                run.grid_pos, run.steps = int(self.istate[GRID_POS]), int(self.istate[STEPS])
                solver.nfev += int(self.istate[CALLS])
                good = _leading_bounded(rows[:n])
                run.rows.commit(good)
            run.plan.fused.check()               # an FMU call that failed: its FMUError
            if good < n:
                run.rows.commit(1)
                run._not_finite(at[good], rows[good])
            if code not in (ROOM, PAUSE):
                return code
