"""The CVODE solver of a run (solver = "CVODE"): one interval of cosim.simulate's loop, t0
to the next sample hit or time event, stepped by a compiled driver that calls
CVode(CV_ONE_STEP) through its address (cosim.cvode).

After each step the driver checks the states (cosim.overflow's bound), fills the output
grid rows from CVodeGetDky (or the row of the step without a grid) and calls the step
hooks (an FMU's completedIntegratorStep through its address). It returns to Python only
at a zero crossing (CVODE's root finding), a step event, the interval's end, a failure,
when its rows are full or every BUDGET steps (an interrupt is seen there); Python handles
the event as the engine does for every solver (cosim.events) and CVODE starts again.
"""
import math

import numpy as np
from numba import carray, njit

from . import cvode
from . import program as pg
from .errors import SimulationError, SolverFailed, Terminate
from .culprit import calm, culprit as blame
from .events import after_event
from .fmi import kernel as fmikernel
from .overflow import OVERFLOW, bounded, first, what, within
from .pointers import float_pointer, int_pointer

DONE, ROOT, ROOM, PAUSE, FAILED, NOT_FINITE, BAD_ROW, STEP_EVENT, TERMINATE, HOOK_FAILED, \
    STALLED = range(11)
T, T_STOP, T_OLD, FLOOR = range(4)                                  # fstate
GRID_POS, N_ROWS, PHASE, KIND, FLAG, WHICH, STATUS, HAS_GRID, SMALL = range(9)   # istate
STEP, FILL, HOOKS = range(3)                                        # PHASE
INSIDE, LAST, AT_ROOT = range(3)                                    # KIND of the last step
CVODE_FN, DKY_FN, ROOT_INFO_FN, MEM, Y, KY, TRET = range(7)        # the calls table
H_X0, H_X1, H_U_INDEX, H_N_U, H_U_AT, H_P_AT, H_FN, H_FLAGS, HOOK_WIDTH = range(9)
CV_ONE_STEP, CV_TSTOP_RETURN, CV_ROOT_RETURN = 2, 1, 2
BUDGET = 1 << 14                    # steps per call of the driver
STALL_FLOOR, STALL_COUNT = 1e-10, 10_000    # as cosim.simulate's: steps below the floor (times
#                                             max(1, t_end)) this many times in a row stall
ROWS_AT_ONCE = 4096


@njit(cache=True)
def _row(prog, B, t, x, log_index, times, rows, n):
    """Row n: the logged signals at (t, x); whether they are within bounds."""
    pg.outputs(t, x, prog, B)
    times[n] = t
    for j in range(log_index.size):
        rows[n, j] = B[log_index[j]]
    return within(rows[n])


@njit(cache=True)
def _hooks(t, x, B, hooks, istate):
    """Each hook's completedIntegratorStep at (t, x): DONE, or the code to return."""
    for k in range(hooks.shape[0]):
        h = hooks[k]
        u = cvode.gather(B, h[H_U_INDEX], h[H_U_AT], h[H_N_U])
        cell = carray(int_pointer(np.int64(carray(float_pointer(h[H_P_AT]), 1)[0])),
                      fmikernel.CELL_SIZE)
        istate[WHICH] = k
        if not fmikernel._prepare(t, x[h[H_X0]:h[H_X1]], u, cell):
            return HOOK_FAILED
        flags = carray(int_pointer(h[H_FLAGS]), 2)
        flags[0], flags[1] = 0, 0
        s = fmikernel.ccall(h[H_FN], (cell[fmikernel.COMPONENT], np.int64(1), h[H_FLAGS],
                                      h[H_FLAGS] + 8))
        if s >= 2:
            istate[STATUS] = s
            return HOOK_FAILED
        if flags[1] != 0:
            return TERMINATE
        if flags[0] != 0:
            return STEP_EVENT
    return DONE


@njit(cache=True)
def advance(calls, x, dky, ctx, grid, log_index, hooks, fstate, istate, times, rows,
            hooks_need_outputs):
    """Step CVODE from fstate[T] towards fstate[T_STOP], rows into times/rows from
    istate[N_ROWS]; returns DONE, ROOT, ROOM (rows full), PAUSE (BUDGET steps), FAILED
    (istate[FLAG]: CVODE's flag), NOT_FINITE (the states), BAD_ROW (the last row),
    STEP_EVENT, TERMINATE, HOOK_FAILED (hook istate[WHICH], status istate[STATUS]) or
    STALLED (STALL_COUNT steps in a row below fstate[FLOOR])."""
    prog, B, t_left = pg._arrays(ctx)
    tret = carray(float_pointer(calls[TRET]), 1)
    t, t_stop = fstate[T], fstate[T_STOP]
    pos, n, cap, ng = istate[GRID_POS], istate[N_ROWS], times.size, grid.size
    has_grid = istate[HAS_GRID] != 0
    phase, kind = istate[PHASE], istate[KIND]
    steps, code = 0, DONE
    while True:
        if phase == STEP:
            if steps >= BUDGET:
                code = PAUSE
                break
            flag = fmikernel.ccall(calls[CVODE_FN], (calls[MEM], t_stop, calls[Y], calls[TRET],
                                                     np.int64(CV_ONE_STEP)))
            if flag < 0:
                istate[FLAG] = flag
                code = FAILED
                break
            fstate[T_OLD] = t
            t = tret[0]
            steps += 1
            istate[SMALL] = istate[SMALL] + 1 if t - fstate[T_OLD] < fstate[FLOOR] else 0
            if istate[SMALL] > STALL_COUNT:
                code = STALLED
                break
            if not within(x):
                code = NOT_FINITE
                break
            kind = INSIDE
            if flag == CV_ROOT_RETURN:
                kind = AT_ROOT
            elif flag == CV_TSTOP_RETURN or t >= t_stop - 1e-12 * max(1.0, abs(t_stop)):
                kind = LAST
            phase = FILL
        if phase == FILL:
            full = False
            if has_grid:
                while pos < ng and (grid[pos] <= t + 1e-12 if kind == INSIDE
                                    else grid[pos] < t - 1e-12):
                    if n >= cap:
                        full = True
                        break
                    fmikernel.ccall(calls[DKY_FN], (calls[MEM], grid[pos], np.int64(0),
                                                    calls[KY]))
                    ok = _row(prog, B, grid[pos], dky, log_index, times, rows, n)
                    n += 1
                    pos += 1
                    if not ok:
                        code = BAD_ROW
                        break
            elif kind == INSIDE:
                if n >= cap:
                    full = True
                else:
                    ok = _row(prog, B, t, x, log_index, times, rows, n)
                    n += 1
                    if not ok:
                        code = BAD_ROW
            if full:
                code = ROOM
                break
            if code == BAD_ROW:
                break
            phase = HOOKS
        if kind == AT_ROOT:
            code = ROOT
            break
        if hooks.shape[0]:
            if hooks_need_outputs:
                pg.outputs(min(t, t_left), x, prog, B)
            code = _hooks(t, x, B, hooks, istate)
            if code != DONE:
                phase = STEP
                break
        phase = STEP
        if kind == LAST:
            code = DONE
            break
    fstate[T] = t
    istate[GRID_POS], istate[N_ROWS], istate[PHASE], istate[KIND] = pos, n, phase, kind
    return code


def _leading_bounded(rows):
    """How many of the rows, from the first, are within cosim.overflow's bound."""
    ok = np.all(np.abs(rows) <= OVERFLOW, axis=1)
    return int(ok.size if ok.all() else np.argmin(ok))


def reason(run):
    """Why the run's plan cannot be stepped by CVODE ('' when it can): a fused plan with
    states, whose zero crossings and step hooks are all compiled (FMUs on the compiled path)."""
    plan = run.plan
    if plan.fused is None:
        return "the plan is not fused (a block has no compiled kernel)"
    if plan.drive is not None:
        return "signals are driven from outside (a master)"
    if not plan.n_states:
        return "the diagram has no continuous states"
    for e in plan.crossing + run.step_hooks:
        events = getattr(e.block, "compiled_events", None)
        if events is None or events() is None:
            what_ = "zero crossings" if e in plan.crossing else "step hook"
            return f"block '{e.name}': its {what_} are not compiled"
    return ""


def integrate(run, method, t0, x0, t_stop, z_prev, bar):
    """The run's interval t0 -> t_stop with CVODE: (t, x, z, h, event) as Run._integrate."""
    if run.cvode is None:
        problem = reason(run)
        if problem:
            raise SimulationError(f"solver {method}: {problem} (use auto, Radau or LSODA)",
                                  run.result())
        run.cvode = Loop(run)
    return run.cvode.integrate(t0, x0, t_stop, z_prev, bar)


class Tables:
    """A run's compiled zero crossings and step hooks: the crossing rows (cosim.cvode's
    ROW_WIDTH), the hook table (HOOK_WIDTH), whether either needs the outputs first, and
    the arrays their addresses point into (kept alive here)."""

    def __init__(self, run):
        self.run, plan = run, run.plan
        self.keep = []
        self.crossing = []
        for e in plan.crossing:
            params, nz, _ = e.block.compiled_events()
            self.crossing.append([e.xs.start, e.xs.stop, e.zs.start, e.zs.start + nz,
                                  *self._inputs(e), int(params.ctypes.data)])
            self.keep.append(params)
        hooks = []
        for e in run.step_hooks:
            params, _, fn = e.block.compiled_events()
            u_index, n_u, u_at = self._inputs(e)
            hooks.append([e.xs.start, e.xs.stop, u_index, n_u, u_at, int(params.ctypes.data),
                          fn, self._address(np.zeros(2, dtype=np.int64))])
            self.keep.append(params)
        self.hooks = np.array(hooks, dtype=np.int64).reshape(-1, HOOK_WIDTH)
        self.hooks_need_outputs = any(h[H_N_U] for h in hooks)
        self.outputs_first = any(row[cvode.N_U] for row in self.crossing)
        self.log_index = np.ascontiguousarray(run.log_index + plan.fused.d.size, dtype=np.int64)
        self.grid = run.grid if run.grid is not None else np.zeros(0)

    def _address(self, array):
        self.keep.append(array)
        return int(array.ctypes.data)

    def _inputs(self, e):
        """[address of the block's input indices into B, their number, address of a buffer]."""
        views = e.in_views
        idx = (np.concatenate([np.arange(v.start, v.stop) if isinstance(v, slice) else v
                               for v in views]) if views else np.zeros(0))
        idx = np.asarray(idx, dtype=np.int64) + self.run.plan.fused.d.size
        return [self._address(idx), idx.size, self._address(np.zeros(max(idx.size, 1)))]


def terminated(run, code, which, status, t):
    """The Terminate of a step hook's return code (TERMINATE, HOOK_FAILED: its FMUError)."""
    e = run.step_hooks[which]
    if code == HOOK_FAILED:
        e.block._compiled_failed("completedIntegratorStep", status)
    return Terminate(f"{e.block.where}: the FMU ended the simulation at "
                     f"t = {t:.6g} s (completedIntegratorStep)", e.block, t, t)


class Loop:
    """CVODE over a run's plan: the solver, the driver's tables and its state."""

    def __init__(self, run):
        self.run, plan = run, run.plan
        tables = self.tables = Tables(run)
        self.hooks, self.hooks_need_outputs = tables.hooks, tables.hooks_need_outputs
        self.solver = s = cvode.Solver(plan.fused, plan.n_states, run.rtol, run.atol,
                                       run.max_step, tables.crossing, plan.n_zero_crossings,
                                       tables.outputs_first)
        self.tret = np.zeros(1)
        f = s.lib.functions
        self.calls = np.array([f["CVode"], f["CVodeGetDky"], f["CVodeGetRootInfo"], s.mem, s.y,
                               s.ky, self.tret.ctypes.data], dtype=np.int64)
        self.grid, self.log_index = tables.grid, tables.log_index
        self.fstate, self.istate = np.zeros(4), np.zeros(9, dtype=np.int64)
        self.fstate[FLOOR] = STALL_FLOOR * max(1.0, abs(run.t_start), run.t_end)
        self.istate[HAS_GRID] = run.grid is not None
        self.root_info = np.zeros(max(plan.n_zero_crossings, 1), dtype=np.int32)

    def integrate(self, t0, x0, t_stop, z_prev, bar):
        run, plan, s = self.run, self.run.plan, self.solver
        if t_stop - t0 <= 1e-12 * max(1.0, abs(t_stop)):    # a step event at t_stop before
            return t_stop, x0, z_prev, 0.0, False
        s.restart(t0, x0, t_stop, z_prev if z_prev is not None else ())
        fstate, istate = self.fstate, self.istate
        fstate[T], fstate[T_STOP], fstate[T_OLD] = t0, t_stop, t0
        istate[PHASE], istate[GRID_POS], istate[SMALL] = STEP, run.grid_pos, 0
        try:
            while True:
                at, rows = run.rows.space(ROWS_AT_ONCE)
                istate[N_ROWS] = 0
                try:
                    code = advance(self.calls, s.x, s.dky, s.ctx, self.grid, self.log_index,
                                   self.hooks, fstate, istate, at, rows,
                                   self.hooks_need_outputs)
                finally:                # the rows filled count, even under a Ctrl-C
                    n = int(istate[N_ROWS])
                    run.grid_pos = int(istate[GRID_POS])
                    good = _leading_bounded(rows[:n])
                    run.rows.commit(good)
                plan.fused.check()               # an FMU call that failed: its FMUError
                if good < n:
                    run.rows.commit(1)
                    run._not_finite(at[good], rows[good])
                t = float(fstate[T])
                if bar is not None:
                    bar.update(t - run.t_start - bar.n)
                if code == STEP_EVENT:
                    x_ev, goes_on = self._step_event(t)
                    if goes_on:
                        continue
                    return t, x_ev, z_prev, t - float(fstate[T_OLD]), True
                if code not in (ROOM, PAUSE):
                    return self._returned(code, t, t_stop, z_prev)
        finally:
            steps, rhs_calls, jacobians = s.counts()
            run._tally(rhs_calls, jacobians, steps)
            run.steps += steps

    def _step_event(self, t):
        """The event iteration of a step event at t: (x after it, whether CVODE goes on).
        CVODE goes on without starting again at order 1 (as accurate as without the event)
        where the event changed nothing it integrates (states, discrete states, the next
        time events) and t is inside the interval."""
        run, plan, s = self.run, self.run.plan, self.solver
        x, d = s.x.copy(), plan.d.copy()
        times = [e.block.next_time_event(t) for e in run.time_events]
        x_ev = plan.events(t, x, np.ones(plan.n_zero_crossings, bool))
        plan.major_step(t, x_ev, [])
        run.record_point(t)
        return x_ev, (self.istate[KIND] != LAST and np.array_equal(x_ev, x)
                      and np.array_equal(plan.d, d)
                      and times == [e.block.next_time_event(t) for e in run.time_events])

    def _returned(self, code, t, t_stop, z_prev):
        """What the driver's return code means: (t, x, z, h, event) or the error."""
        run, plan, s = self.run, self.run.plan, self.solver
        x = s.x.copy()
        h = t - float(self.fstate[T_OLD])
        if code == FAILED:
            culprit = blame(plan, t, x)
            raise SolverFailed(f"solver CVODE failed at t = {t:.6g} s: "
                               f"{s.explain(int(self.istate[FLAG]))}{culprit}", run.result(),
                               calm(culprit))
        if code == STALLED:
            culprit = blame(plan, t, x)
            raise SolverFailed(f"solver CVODE: no progress at t = {t:.6g} s: {STALL_COUNT} steps "
                               f"in a row below {self.fstate[FLOOR]:.3g} s{culprit}",
                               run.result(), calm(culprit))
        if code == NOT_FINITE:
            i = first(x) if not bounded(x) else 0
            raise SimulationError(f"state of block '{plan.state_owner[i]}' {what(x[i])} at "
                                  f"t = {t:.6g} s{blame(plan, t, x)}", run.result())
        if code in (TERMINATE, HOOK_FAILED):
            raise terminated(run, code, int(self.istate[WHICH]), int(self.istate[STATUS]), t)
        if code == ROOT:
            s.lib.CVodeGetRootInfo(s.mem, self.root_info.ctypes.data)
            fired = self.root_info[:plan.n_zero_crossings] != 0
            x_ev = plan.events(t, x, fired)
            plan.major_step(t, x_ev, [])
            t_ev, x_ev, z_ev = after_event(plan, t, x_ev)
            run.record_point(t_ev)
            return t_ev, x_ev, z_ev, h, True
        # DONE: at t_stop, the indicators from the left (their last sign where one is 0)
        z = None
        if plan.n_zero_crossings:
            z = plan.zero_crossings(math.nextafter(t_stop, -math.inf), x)
            if z_prev is not None:
                z = np.where(z == 0.0, z_prev, z)
        return t_stop, x, z, h, False
