"""The Co-Simulation master's native part between two of its nodes in compiled code: the
fused program's states integrated by scipy's RK45 step for step (cosim.rk45) while the
FMU outputs follow their cubic in time (the master's drive), with no Python per step.

It is cosim.simulate's `_integrate` for such an interval (RK45 with a first step, no zero
crossing, no step hook, no kernel calling foreign code): the same steps, the same grid
points (dense output) or a row at every step, handed back as (t, state) rows to record.
Where scipy would fail, a state is not finite, steps stall or the rows do not fit, it
returns BAIL and the caller integrates the interval with scipy, with its errors.
"""
import numpy as np
from numba import njit

from cosim import rk45
from cosim.overflow import within
from cosim.stepping import STALL_FLOOR

DONE, BAIL = 0, 1
STALL_COUNT = 10_000                                  # cosim.simulate's
ROWS = 256                                            # rows to record, per interval


@njit(cache=True)
def interval(t, x, t_stop, h_abs, rtol, atol, max_step, floor, prog, buf, drive, grid, pos,
             has_grid, W, times, states):
    """From (t, x) to t_stop (x changed in place on DONE); returns (code, last step h,
    rhs calls, steps, rows): the rows' times and states in times[:rows], states[:rows]."""
    nx, ng, cap = x.size, grid.size, times.size
    t_left = np.nextafter(t_stop, -np.inf)
    y, y_old = x.copy(), np.empty(nx)
    rk45.rhs(t, y, t_left, prog, buf, W[0], drive)
    calls, steps, rows, small, h = 1, 0, 0, 0, 0.0
    h_abs = min(h_abs, t_stop - t)
    while True:
        ok, t_new, h_abs, c = rk45.step(t, y, h_abs, t_stop, max_step, rtol, atol, t_left,
                                        prog, buf, W, drive)
        calls += c
        if not ok:
            return BAIL, h, calls, steps, 0
        for i in range(nx):
            y_old[i] = y[i]
            y[i] = W[rk45.Y_NEW, i]
        if not within(y):                            # not bounded: scipy's path says so
            return BAIL, h, calls, steps, 0
        h = t_new - t
        t = t_new
        steps += 1
        small = small + 1 if h < floor else 0
        if small > STALL_COUNT:
            return BAIL, h, calls, steps, 0
        last = t_new >= t_stop - 1e-12 * max(1.0, abs(t_stop))
        if has_grid:
            use_dense = pos < ng and grid[pos] <= t_new
            while pos < ng and (grid[pos] < t_new - 1e-12 or
                                (not last and grid[pos] <= t_new + 1e-12)):
                if rows >= cap:
                    return BAIL, h, calls, steps, 0
                times[rows] = grid[pos]
                if use_dense:
                    rk45.dense(grid[pos], t_new - h, t_new, y_old, W, states[rows])
                else:
                    states[rows] = y
                rows += 1
                pos += 1
        elif not last:
            if rows >= cap:
                return BAIL, h, calls, steps, 0
            times[rows] = t_new
            states[rows] = y
            rows += 1
        if last:
            for i in range(nx):
                x[i] = y[i]
            return DONE, h, calls, steps, rows
        for i in range(nx):
            W[0, i] = W[rk45.STAGES, i]


class Driven:
    """The compiled interval for one MasterRun (see `usable`); work arrays kept; counts: the
    intervals it integrated and those it left to scipy."""

    def __init__(self, run):
        plan = run.plan
        self.run, self.plan = run, plan
        self.W = np.zeros((rk45.WORK_ROWS, plan.n_states))
        self.times = np.empty(ROWS)
        self.states = np.empty((ROWS, plan.n_states))
        self.idx = np.ascontiguousarray(run.idx, dtype=np.int64)
        self.grid = np.zeros(0) if run.grid is None else np.ascontiguousarray(run.grid, float)
        self.floor = STALL_FLOOR * max(1.0, abs(run.t_start), run.t_end)
        self.counts = {"compiled": 0, "scipy": 0}     # result.info["native_intervals"]

    @staticmethod
    def usable(run):
        """True when the run's native part can take the compiled interval."""
        plan = run.plan
        return (plan.fused is not None and not plan.fused.checks and plan.n_states > 0
                and plan.n_zero_crossings == 0 and not run.step_hooks)

    def integrate(self, t0, x0, t_stop, h_last):
        """(t_stop, x, h) as cosim.simulate's _integrate gives them, or None: BAIL."""
        run, plan = self.run, self.plan
        x = np.array(x0, dtype=float)
        if run.pieces:                  # outputs at the nodes: the broken line is Python's
            return None
        drive = (plan.S, self.idx, np.ascontiguousarray(run.C, dtype=float), float(run.t0))
        code, h, calls, steps, n = interval(
            float(t0), x, float(t_stop), float(h_last), run.rtol, run.atol, run.max_step,
            self.floor,
            plan.fused.prog, plan.fused.B, drive, self.grid, run.grid_pos,
            run.grid is not None, self.W, self.times, self.states)
        if code != DONE:
            return None
        self.counts["compiled"] += 1
        run.steps += steps
        run._tally(calls, 0)
        for k in range(n):
            plan.continuous_outputs(self.times[k], self.states[k])
            run.record(self.times[k])
            if run.grid is not None:
                run.grid_pos += 1
        return t_stop, x, h
