"""The Co-Simulation master's native part between two of its nodes in compiled code: the
fused program's states integrated step for step by scipy's RK45 step (cosim.rk45), or where
the run's solver is ROS34PW2 or Rodas3 (auto's on a native part stiff between the
communication points: cosim.simulate's _choose_method) by the compiled Rosenbrock steps
(cosim.rosw: the Jacobian and its LU kept across the steps, nodes and passes while the step
stays; cosim.rodas), while the FMU outputs follow their cubic in time (the master's drive),
with no Python per step.

It is cosim.simulate's `_integrate` for such an interval (RK45 with a first step, no zero
crossing, no step hook, no kernel calling foreign code): the same steps, the same grid
points (RK45's dense output; a Rosenbrock step ends at the grid points) or a row at every
step, handed back as (t, state) rows to record. Where scipy would fail, a state is not
finite, steps stall or the rows do not fit, it returns BAIL and the caller integrates the
interval with scipy (a Rosenbrock method's interval with Radau), with its errors.
"""
import numpy as np
from numba import njit

from cosim import rk45, rodas, rosw
from cosim.rosw import METHODS   # the method by index
from cosim.overflow import within
from cosim.stepping import STALL_FLOOR

DONE, BAIL = 0, 1
STALL_COUNT = 10_000                                  # cosim.simulate's
ROWS = 256                                            # rows to record, per interval


@njit(cache=True)
def interval(t, x, t_stop, h_abs, rtol, atol, max_step, floor, prog, buf, drive, grid, pos,
             has_grid, W, method, R, piv, scratch, times, states):
    """From (t, x) to t_stop (x changed in place on DONE); returns (code, last step h or
    the Rosenbrock method's next proposal, rhs calls, Jacobians, steps, rows): the rows'
    times and states in times[:rows], states[:rows]. method: an index in METHODS (RK45's
    work W; a Rosenbrock method's R, piv, scratch, its Jacobian kept in R)."""
    nx, ng, cap = x.size, grid.size, times.size
    stiff = method != 0
    F = R[2 * nx:]                                    # the Rosenbrock rows past J and LU
    t_left = np.nextafter(t_stop, -np.inf)
    y, y_old = x.copy(), np.empty(nx)
    rk45.rhs(t, y, t_left, prog, buf, F[rodas.F0] if stiff else W[0], drive)
    calls, jacs, steps, rows, small, h = 1, 0, 0, 0, 0, 0.0
    h_abs = min(h_abs, t_stop - t)
    while True:
        if stiff:                 # no dense output: a step ends at each grid point instead
            ok, t_new, h_abs, c, j = rosw.grid_step(method, t, y, min(h_abs, max_step), t_stop,
                                                    grid, pos, has_grid, rtol, atol, t_left,
                                                    prog, buf, scratch, R, piv, drive)
            jacs += j
        else:
            ok, t_new, h_abs, c = rk45.step(t, y, h_abs, t_stop, max_step, rtol, atol,
                                            t_left, prog, buf, W, drive)
        calls += c
        if not ok:
            return BAIL, h, calls, jacs, steps, 0
        new = F[rodas.Y_NEW] if stiff else W[rk45.Y_NEW]
        for i in range(nx):
            y_old[i] = y[i]
            y[i] = new[i]
        if not within(y):                            # not bounded: scipy's path says so
            return BAIL, h, calls, jacs, steps, 0
        h = t_new - t
        t = t_new
        steps += 1
        small = small + 1 if h < floor else 0
        if small > STALL_COUNT:
            return BAIL, h, calls, jacs, steps, 0
        last = t_new >= t_stop - 1e-12 * max(1.0, abs(t_stop))
        if has_grid:
            use_dense = not stiff and pos < ng and grid[pos] <= t_new
            while pos < ng and (grid[pos] < t_new - 1e-12 or
                                (not last and grid[pos] <= t_new + 1e-12)):
                if rows >= cap:
                    return BAIL, h, calls, jacs, steps, 0
                times[rows] = grid[pos]
                if use_dense:
                    rk45.dense(grid[pos], t_new - h, t_new, y_old, W, states[rows])
                elif stiff and grid[pos] < t_new - 1e-12:  # at the start (steps end at points)
                    states[rows] = y_old
                else:
                    states[rows] = y
                rows += 1
                pos += 1
        elif not last:
            if rows >= cap:
                return BAIL, h, calls, jacs, steps, 0
            times[rows] = t_new
            states[rows] = y
            rows += 1
        if last:
            for i in range(nx):
                x[i] = y[i]
            return DONE, h_abs if stiff else h, calls, jacs, steps, rows
        if stiff:                                    # f at the new point: the next step's
            rk45.rhs(t_new, y, t_left, prog, buf, F[rodas.F0], drive)
            calls += 1
        else:
            for i in range(nx):
                W[0, i] = W[rk45.STAGES, i]


class Driven:
    """The compiled interval for one MasterRun (see `usable`); work arrays kept; counts: the
    intervals it integrated and those it left to scipy. method: the run's between the nodes
    (set with `use`); a Rosenbrock method's Jacobian and LU kept in R, piv (saved with the
    master's snapshot: a repeated pass starts from the same ones)."""

    def __init__(self, run):
        plan = run.plan
        self.run, self.plan = run, plan
        n = plan.n_states
        self.W = np.zeros((rk45.WORK_ROWS, n))
        self.method = "RK45"
        self.R, self.piv = rodas.work(0)
        self.scratch = plan.fused._scratch()
        self.times = np.empty(ROWS)
        self.states = np.empty((ROWS, n))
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

    @staticmethod
    def takes_rosenbrock(run):
        """True when it can also take the Rosenbrock methods (scalar tolerances, as the
        segment loop's)."""
        return (Driven.usable(run) and np.ndim(run.rtol) == 0 and np.ndim(run.atol) == 0
                and run.rtol >= 100 * np.finfo(float).eps)

    def use(self, method):
        """Integrate with `method` (one of METHODS) from now on: new work, no Jacobian."""
        n = self.plan.n_states
        self.method = method
        self.R, self.piv = rosw.method_work(method, n)

    def save(self):
        """What a rolled-back pass needs to repeat exactly: the kept Jacobian and LU."""
        return (self.R.copy(), self.piv.copy()) if self.method == "ROS34PW2" else None

    def load(self, saved):
        if saved is not None:
            self.R[:], self.piv[:] = saved

    def forget(self):
        """After an interval integrated elsewhere: a new Jacobian at the next step."""
        if self.method == "ROS34PW2":
            rosw.forget(self.R)

    def args(self):
        """The interval's work arguments: W, method index, R, piv, scratch."""
        return self.W, METHODS.index(self.method), self.R, self.piv, self.scratch

    def integrate(self, t0, x0, t_stop, h_last):
        """(t_stop, x, h) as cosim.simulate's _integrate gives them, or None: BAIL."""
        run, plan = self.run, self.plan
        x = np.array(x0, dtype=float)
        if run.pieces:                  # outputs at the nodes: the broken line is Python's
            return None
        drive = (plan.S, self.idx, np.ascontiguousarray(run.C, dtype=float), float(run.t0))
        code, h, calls, jacs, steps, n = interval(
            float(t0), x, float(t_stop), float(h_last or np.inf), run.rtol, run.atol,
            run.max_step, self.floor, plan.fused.prog, plan.fused.B, drive, self.grid,
            run.grid_pos, run.grid is not None, *self.args(), self.times, self.states)
        if code != DONE:
            return None
        self.counts["compiled"] += 1
        run.steps += steps
        run._tally(calls, jacs)
        for k in range(n):
            plan.continuous_outputs(self.times[k], self.states[k])
            run.record(self.times[k])
            if run.grid is not None:
                run.grid_pos += 1
        return t_stop, x, h
