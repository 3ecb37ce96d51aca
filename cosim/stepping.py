"""One interval of the simulation loop stepped by scipy's solvers (cosim.simulate.Run's steps).

From t0 towards t_stop a solver of scipy.integrate takes steps (RK45's in compiled code where
cosim.rk45_loop can take them; CVODE's in cosim.cvode_loop); after each the zero crossings
are checked (a crossing is located on the step's dense output, the interval integrated
again up to it and the event handled), the output grid or the step's row recorded and the
step hooks called. LSODA on an output grid without crossings or hooks integrates whole
segments in ODEPACK's own loop (odeint). Inside the interval the right-hand side sees the
signals that jump at t_stop from the left.
"""
import math

import numpy as np
from scipy import integrate, sparse

from . import rk45_loop
from .culprit import calm as _calm, culprit as _culprit
from .errors import BecameStiff, SimulationError, SolverFailed
from .events import after_event, crossed, locate
from .modes import mode_sizes
from .overflow import bounded, first, what

_CLASSES = {"RK45": integrate.RK45, "RK23": integrate.RK23, "DOP853": integrate.DOP853,
            "Radau": integrate.Radau, "BDF": integrate.BDF, "LSODA": integrate.LSODA}
IMPLICIT = ("Radau", "BDF", "LSODA", "CVODE", "Rodas3", "ROS34PW2")
STALL_FLOOR = 1e-10    # a step or an event advancing less than this times max(1, t_end) ...
STALL_COUNT = 10_000   # ... this many times in a row is no progress: the run stops
# Newton tolerance of Radau and BDF (in units of the error tolerance): scipy tightens it to
# sqrt(rtol) (RADAU5's default), which at rtol 1e-8 on a stiff diagram at rest asks the
# increments to fall below the roundoff of the right-hand side, and the steps collapse;
# 0.03 is the default's own value at rtol >= 1e-3 (the error estimate still holds the step)
NEWTON_TOL = 0.03


class ScipySteps:
    """The interval integration of cosim.simulate.Run (a mixin: it uses the run's plan,
    tolerances, grid, recording and solver choice)."""

    def _left_limited(self, t_stop, structure=None):
        """(t_left, rhs, jac) for an interval ending at t_stop; jac is None on the generic path.

        Inside the interval, signals that jump at t_stop (a Step, a held table) keep their
        value from the left: the solver's last stage at t_stop must not see the new value.
        On the fused path both call the compiled interpreter (copies of the buffers it fills);
        structure "banded" gives the Jacobian in band storage, "sparse" as a CSC matrix."""
        plan = self.plan
        t_left = math.nextafter(t_stop, -math.inf)
        if plan.fused is None:
            def rhs(t, x):
                return plan.rhs(t if t < t_left else t_left, x)
            return t_left, rhs, None
        fill_rhs, fill_jac = plan.fused.solver_functions(t_left, banded=structure == "banded")

        def rhs(t, x):              # a new array: the solvers keep what it returns
            return fill_rhs(t, np.ascontiguousarray(x, dtype=float)).copy()

        if structure == "sparse":
            rows, cols = plan.fused.pattern
            shape = (plan.n_states, plan.n_states)

            def jac(t, x):
                J = fill_jac(t, np.ascontiguousarray(x, dtype=float))
                return sparse.csc_matrix((J[rows, cols], (rows, cols)), shape=shape)
        else:
            def jac(t, x):
                return fill_jac(t, np.ascontiguousarray(x, dtype=float)).copy()
        return t_left, rhs, jac


    def _integrate_segment(self, t0, x0, t_stop):
        """Integrate t0 -> t_stop with odeint (LSODA, stepping in Fortran); record the grid.
        None, with nothing recorded, when the states went not finite on the way."""
        plan = self.plan
        banded = self.structure("LSODA") == "banded"
        band = dict(zip(("ml", "mu"), self.plan.fused.band)) if banded else {}
        if plan.fused is not None:          # ODEPACK copies what these fill (C-contiguous x)
            f_rhs, f_jac = plan.fused.solver_functions(math.nextafter(t_stop, -math.inf),
                                                       banded)
        else:
            _, f_rhs, f_jac = self._left_limited(t_stop)
        g = self.grid
        lo = max(self.grid_pos, int(np.searchsorted(g, t0 + 1e-12, side="right")))
        hi = max(lo, int(np.searchsorted(g, t_stop - 1e-12, side="left")))
        times = np.concatenate([[t0], g[lo:hi], [t_stop]])
        hmax = self.max_step if np.isfinite(self.max_step) else 0.0
        ys, info = integrate.odeint(f_rhs, x0, times, Dfun=f_jac, tfirst=True,
                                    rtol=self.rtol, atol=self.atol, hmax=hmax, mxstep=10**7,
                                    full_output=True, tcrit=[t_stop], **band)
        self._tally(info["nfe"][-1], info["nje"][-1], info["nst"][-1])
        if info["message"] != "Integration successful.":
            done = np.flatnonzero(info["tcur"] > 0)
            t_fail = float(info["tcur"][done[-1]]) if done.size else t0
            for tg, y in zip(times[1:-1], ys[1:-1]):
                if tg < t_fail and np.all(np.isfinite(y)):
                    plan.continuous_outputs(tg, y)
                    self.record(tg)
            raise SimulationError(f"solver LSODA failed at t = {t_fail:.6g} s: {info['message']}"
                                  f"{_culprit(plan, t_fail, ys[-1])}", self.result())
        if not bounded(ys) or info["tcur"][-1] < t_stop - 1e-12 * max(1.0, abs(t_stop)):
            return None     # also a "success" short of t_stop: ODEPACK took NaN error estimates
        if plan.fused is not None and hi > lo:
            at, rows = self.rows.space(hi - lo)
            at[:] = times[1:-1]
            plan.fused.output_rows(at, ys[1:-1], self.log_index, rows)
            self._commit(at, rows)
        else:
            for tg, y in zip(times[1:-1], ys[1:-1]):
                plan.continuous_outputs(tg, y)
                self.record(tg)
        self.grid_pos = hi
        return t_stop, ys[-1].copy()

    def _integrate(self, method, t0, x0, t_stop, z_prev, h_last, bar, stiff_check=False):
        """Integrate from t0 towards t_stop; stop early at an event. Returns (t, x, z, h, event).
        stiff_check: under auto, an explicit method raises BecameStiff when the diagram has
        become stiff (cosim.retry takes over)."""
        if method == "CVODE":               # stepped by compiled code
            from .cvode_loop import integrate
            return integrate(self, method, t0, x0, t_stop, z_prev, bar)
        plan = self.plan
        kwargs = dict(rtol=self.rtol, atol=self.atol, max_step=self.max_step)
        if h_last and t_stop > t0:
            kwargs["first_step"] = min(h_last, t_stop - t0)
        structure = self.structure(method)
        t_left, rhs, jac = self._left_limited(t_stop, structure)
        if method in IMPLICIT and jac is not None:
            kwargs["jac"] = jac
            if structure == "banded":
                kwargs["lband"], kwargs["uband"] = plan.fused.band
        solver = (_CLASSES[method](rhs, t0, x0, t_stop, **kwargs) if plan.n_states
                  else _NoStates(t0, t_stop, self.max_step))
        if hasattr(solver, "newton_tol"):
            solver.newton_tol = max(solver.newton_tol, NEWTON_TOL)
        floor, small = STALL_FLOOR * max(1.0, abs(self.t_start), self.t_end), 0
        check = stiff_check and self.auto and method not in IMPLICIT
        compiled = rk45_loop.interval(self, method, solver, t_stop, bar)
        try:
            while True:
                if compiled is not None:        # whole steps in compiled code
                    kind, value, z_prev = compiled.steps(solver, z_prev, check)
                    if kind == rk45_loop.RETURN:
                        return value
                    if kind == rk45_loop.SCIPY:
                        compiled = None
                        continue
                    (t_old, x_old), t_new, x_new = value, solver.t, solver.y
                    h = t_new - t_old           # a step whose rest is done here
                else:
                    t_old, x_old = solver.t, solver.y
                    message = solver.step()
                    if solver.status == "failed":
                        culprit = _culprit(plan, solver.t, solver.y)
                        raise SolverFailed(f"solver {method} failed at t = {solver.t:.6g} s: "
                                           f"{message}{culprit}", self.result(), _calm(culprit))
                    t_new, x_new = solver.t, solver.y
                    if not bounded(x_new):
                        raise self._blown_up(t_new, x_new, x_old)
                    h = t_new - t_old
                    small = small + 1 if h < floor else 0
                    if small > STALL_COUNT:
                        raise self._stalled(t_new, x_new, small, floor)
                    self.steps += 1
                if check and self.steps == self.stiff_check:   # auto's explicit choice: stiff now?
                    self.stiff_check *= 10
                    if self._stiff(mode_sizes(plan, x_new, t_new), self.t_end - t_new):
                        raise BecameStiff(f"stiff at t = {t_new:.6g} s after {self.steps} steps",
                                          self.result())
                # a step ending within rounding of t_stop ends the interval (no sliver step, and
                # a grid point at a sample hit is recorded after the hit, not just before it)
                last = (solver.status == "finished"
                        or t_new >= t_stop - 1e-12 * max(1.0, abs(t_stop)))
                dense = None
                if z_prev is not None:
                    z_new = plan.zero_crossings(min(t_new, t_left), x_new)
                    which = np.flatnonzero(crossed(z_prev, z_new))
                    if which.size:
                        dense = solver.dense_output()
                        t_ev, fired = locate(plan, dense, t_old, min(t_new, t_left), z_prev,
                                             which, compiled and compiled.indicators)
                        # the step straddled the crossing: integrate again up to it alone
                        dense = _up_to(method, rhs, jac, t_old, x_old, t_ev, kwargs, dense,
                                       compiled)
                        self.record_grid(t_ev, dense, inclusive=False)
                        x_ev = plan.events(t_ev, dense(t_ev), fired)
                        plan.major_step(t_ev, x_ev, [])
                        t_ev, x_ev, z_ev = after_event(plan, t_ev, x_ev)
                        self.record_point(t_ev)
                        return t_ev, x_ev, z_ev, h, True
                    z_prev = np.where(z_new == 0.0, z_prev, z_new)    # remember the last sign
                if self.grid is not None:
                    if dense is None and (self.grid_pos < len(self.grid)
                                          and self.grid[self.grid_pos] <= t_new):
                        dense = solver.dense_output()
                    self.record_grid(t_new, dense or (lambda s: x_new), inclusive=not last)
                elif not last:
                    plan.continuous_outputs(t_new, x_new)
                    self.record(t_new)
                if self.step_hooks and any(
                        e.block.step_completed(t_new, x_new[e.xs], plan.d[e.ds], e.inputs(plan.S))
                        for e in self.step_hooks):
                    return self._step_event(t_new, x_new.copy(), z_prev, h)
                if bar is not None:
                    bar.update(t_new - self.t_start - bar.n)
                if last:
                    return t_stop, x_new.copy(), z_prev, h, False
        finally:
            self._tally(solver.nfev, solver.njev)

    def _step_event(self, t, x, z, h):
        """A step hook's event at the end of a step (t, x): Run._integrate's return."""
        plan = self.plan
        x_ev = plan.events(t, x, np.ones(plan.n_zero_crossings, bool))
        plan.major_step(t, x_ev, [])
        self.record_point(t)
        return t, x_ev, z, h, True

    def _blown_up(self, t, x, x_before):
        """The SimulationError of a state x at t not within bounds (the step from x_before)."""
        i = first(x)
        return SimulationError(f"state of block '{self.plan.state_owner[i]}' {what(x[i])} at "
                               f"t = {t:.6g} s{_culprit(self.plan, t, x_before)}", self.result())

    def _stalled(self, t, x, small, floor):
        """The SolverFailed of `small` steps in a row below floor (s) up to (t, x)."""
        culprit = _culprit(self.plan, t, x)
        return SolverFailed(f"no progress at t = {t:.6g} s: {small} steps in a row below "
                            f"{floor:.3g} s (stiff: try solver = \"Radau\"){culprit}",
                            self.result(), _calm(culprit))


class _NoStates:
    """The solver of a diagram without continuous states: steps of max_step (or one step)
    to t_stop, so that zero crossings and step hooks are checked as with states."""

    def __init__(self, t0, t_stop, max_step):
        self.t, self.t_bound, self.max_step = t0, t_stop, max_step
        self.y = np.zeros(0)
        self.status, self.nfev, self.njev = "running", 0, 0

    def step(self):
        self.t = min(self.t + self.max_step, self.t_bound)
        if self.t >= self.t_bound:
            self.status = "finished"

    def dense_output(self):
        return lambda s: self.y


def _up_to(method, rhs, jac, t_old, x_old, t_ev, kwargs, dense, compiled=None):
    """Dense output over [t_old, t_ev] of an integration from (t_old, x_old) that ends at the
    crossing t_ev: the stages of the step that straddled it saw the dynamics past it. The
    straddling step's own dense output when t_ev is within rounding of t_old (or there are
    no states). compiled: RK45's compiled loop, which takes the steps where it can."""
    if t_ev - t_old <= 1e-12 * max(1.0, abs(t_ev)) or not np.size(x_old):
        return dense
    options = {k: v for k, v in kwargs.items() if k in ("rtol", "atol", "max_step", "lband",
                                                        "uband")}
    sol = compiled.up_to(rhs, t_old, x_old, t_ev, options) if compiled else None
    if sol is not None:
        return sol
    if method in IMPLICIT and jac is not None:
        options["jac"] = jac
    sol = integrate.solve_ivp(rhs, (t_old, t_ev), x_old, method=method, dense_output=True,
                              **options)
    return sol.sol if sol.success else dense
