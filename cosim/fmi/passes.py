"""The Co-Simulation master's pass (cosim.fmi.master.coupled_pass) in one compiled call, for
the common case: every member a compiled Co-Simulation FMU (cosim.fmi.costep), the native
part driven by RK45 or a Rosenbrock method (cosim.fmi.driven: no zero crossing, no step
hook), Gauss-Seidel order, outputs at the step's ends, and no native sample hit or time
event inside the step.

One call integrates the native part node to node (the FMU outputs driven towards the
guess), takes the outputs at each node, and for each FMU in turn sets its state back (get/
set FMU state through the function pointer), samples its inputs at the nodes (the FMU
outputs going towards the newest values), and steps it (Boole's mean, or value and slope
through setRealInputDerivatives; a feedthrough FMU's outputs read from its inputs at the
end): the same arithmetic as the Python pass, with no Python in between. The rows of the
output grid that fall inside the step are handed back as (t, state) and recorded in Python.
Where a native interval bails (cosim.fmi.driven) or an FMU call fails, the pass returns
None and the master runs the Python pass from the same saved state, with its errors.
"""
import numpy as np
from numba import carray, njit

from cosim import program as pg
from cosim import rk45
from cosim.pointers import int_pointer

from . import costep
from .driven import DONE, ROWS, interval
from .members import MOMENTS, NODES, WEIGHTS

OK, BAIL, FAILED = 0, 1, 2
CALLS, STEPS, ROWS_OUT, JACS = range(4)                     # the counts array


@njit(cache=True)
def _towards(C, hist_t, hist_y, n_pts, z_ptr, ends, t, t1):
    """C = each member's output polynomial through its last n_pts points and (t1, ends)
    (cosim.fmi.members._poly, in powers of s - t)."""
    C[:] = 0.0
    for k in range(n_pts.size):
        for i in range(z_ptr[k], z_ptr[k + 1]):
            a = hist_t[k, 0] - t
            v0 = hist_y[0, i]
            if n_pts[k] == 1:
                b, v1 = t1 - t, ends[i]
            else:
                b, v1 = hist_t[k, 1] - t, hist_y[1, i]
            fab = (v1 - v0) / (b - a)
            c0, c1, c2 = v0 - fab * a, fab, 0.0
            if n_pts[k] == 2:
                fbc = (ends[i] - v1) / (t1 - hist_t[k, 1])
                fabc = (fbc - fab) / (t1 - hist_t[k, 0])
                c0 += fabc * a * b
                c1 -= fabc * (a + b)
                c2 = fabc
            C[0, i], C[1, i], C[2, i] = c0, c1, c2


@njit(cache=True)
def run_pass(t, h, x, h_last, C, own_drive, idx, guess, hist_t, hist_y, n_pts, u0, z_ptr, tol,
             prog, buf, S, grid, pos, has_grid, W, method, R, piv, scratch, times, states,
             node_x, node_S, cells,
             fmu_states, dirty, interp, feed, in_index, in_ptr, z, counts, last_h):
    """One pass from (t, x) over [t, t + h] (x changed in place): OK with the outputs at
    t + h in z, or BAIL / FAILED (nothing to keep). C: the outputs' drive while the native
    part is integrated (4, nz; in powers of s - t), with own_drive the polynomials towards
    the guess written there; tol: rtol, atol, max_step, stall floor.
    W, method, R, piv, scratch: the native part's method and work (cosim.fmi.driven).
    counts: right-hand sides, steps, rows in times/states, Jacobians; last_h[0]: the last
    step (a Rosenbrock method's: its next proposal)."""
    t1 = t + h
    if own_drive:
        _towards(C, hist_t, hist_y, n_pts, z_ptr, guess, t, t1)
    n = 0
    calls, steps, jacs = 0, 0, 0
    t_from = t
    for j in range(1, NODES.size):
        ts = t1 if j == NODES.size - 1 else t + NODES[j] * (t1 - t)      # as the Python pass
        code, h_step, c, jc, st, rows = interval(
            t_from, x, ts, h_last, tol[0], tol[1], tol[2], tol[3], prog, buf, (S, idx, C, t),
            grid, pos, has_grid, W, method, R, piv, scratch, times[n:n + ROWS],
            states[n:n + ROWS])
        if code != DONE:
            return BAIL
        calls += c
        jacs += jc
        steps += st
        h_last = h_step
        n += rows
        if has_grid:
            pos += rows
        t_left = np.nextafter(ts, -np.inf)
        rk45.drive_at(t_left, (S, idx, C, t))
        pg.outputs(t_left, x, prog, buf)
        node_x[j - 1] = x
        node_S[j - 1] = S
        t_from = ts
    current = guess.copy()
    Cs = np.zeros_like(C)
    for k in range(cells.size):
        cell = carray(int_pointer(cells[k]), costep.CELL_SIZE)
        if dirty[k] and costep.set_state(cell, fmu_states[k]) != costep.OK:
            return FAILED
        _towards(Cs, hist_t, hist_y, n_pts, z_ptr, current, t, t1)
        lo, hi = in_ptr[k], in_ptr[k + 1]
        samples = np.empty((NODES.size, hi - lo))
        samples[0] = u0[lo:hi]
        for j in range(1, NODES.size):
            S[:] = node_S[j - 1]
            t_left = np.nextafter(t1 if j == NODES.size - 1 else t + NODES[j] * (t1 - t),
                                  -np.inf)
            rk45.drive_at(t_left, (S, idx, Cs, t))
            pg.outputs(t_left, node_x[j - 1], prog, buf)
            for i in range(lo, hi):
                samples[j, i - lo] = S[in_index[i]]
        S[:] = node_S[NODES.size - 2]
        mean = WEIGHTS @ samples
        y = z[z_ptr[k]:z_ptr[k + 1]]
        if interp[k]:
            slope = 12.0 * (MOMENTS @ samples) / h
            code = costep.ramp_step(cell, t, h, mean - slope * h / 2, slope, y)
        else:
            code = costep.step(cell, t, h, mean, y)
        if code == costep.OK and feed[k]:
            code = costep.read(cell, samples[NODES.size - 1].copy(), y)
        if code != costep.OK:
            return FAILED
        current[z_ptr[k]:z_ptr[k + 1]] = y
    counts[CALLS], counts[STEPS], counts[ROWS_OUT], counts[JACS] = calls, steps, n, jacs
    last_h[0] = h_last
    return OK


class CompiledPass:
    """The compiled pass of one MasterRun (see `usable`), its work arrays; ran: the passes
    it ran (result.info["passes"])."""

    def __init__(self, run):
        self.run, plan = run, run.plan
        members = run.members
        self.cells = np.array([m.block._cs.cell.ctypes.data for m in members], dtype=np.int64)
        ins = [np.concatenate([np.arange(v.start, v.stop) if isinstance(v, slice)
                               else np.asarray(v) for v in m.entry.in_views])
               if m.entry.in_views else np.zeros(0) for m in members]
        self.in_ptr = np.cumsum([0] + [i.size for i in ins]).astype(np.int64)
        self.in_index = np.concatenate(ins + [np.zeros(0)]).astype(np.int64)
        self.z_ptr = np.array([m.z.start for m in members] + [run.idx.size], dtype=np.int64)
        self.interp = np.array([m.interpolate for m in members], dtype=np.bool_)
        self.feed = np.array([m.feedthrough for m in members], dtype=np.bool_)
        d = run.driven
        self.tol = np.array([run.rtol, run.atol, run.max_step, d.floor], dtype=float)
        n_rows = (NODES.size - 1) * ROWS
        self.times, self.states = np.empty(n_rows), np.empty((n_rows, plan.n_states))
        self.node_x = np.empty((NODES.size - 1, plan.n_states))
        self.node_S = np.empty((NODES.size - 1, plan.S.size))
        self.counts, self.last_h = np.zeros(4, dtype=np.int64), np.zeros(1)
        self.fmu_states = np.zeros(len(members), dtype=np.int64)     # where dirty: saved
        self.dirty = np.zeros(len(members), dtype=np.bool_)
        self.ran = 0
        self._at, self._history = None, None

    def history(self):
        """(hist_t, hist_y, n_pts, u0): each member's points its output polynomial goes
        through (cosim.fmi.members.Member.coefficients), and its inputs at the step's start."""
        members, run = self.run.members, self.run
        n_pts = np.empty(len(members), dtype=np.int64)
        hist_t, hist_y = np.zeros((len(members), 2)), np.zeros((2, run.idx.size))
        for k, m in enumerate(members):
            n_pts[k] = n = min(max(m.degree, 1), len(m.history))
            for j, (tj, yj, _) in enumerate(m.history[-n:]):
                hist_t[k, j], hist_y[j, m.z] = tj, yj
        u0 = (members[0].history[-1][2] if len(members) == 1 else
              np.concatenate([m.history[-1][2] for m in members]))
        return hist_t, hist_y, n_pts, np.ascontiguousarray(u0, dtype=float)

    @staticmethod
    def usable(run):
        """True when the run's passes can take the compiled pass (see the module doc)."""
        return (run.driven is not None and run.cp.sweep == "gauss-seidel"
                and run.cp.outputs == "ends" and np.ndim(run.rtol) == 0
                and np.ndim(run.atol) == 0 and all(
                    m.block._cs is not None and (m.block.fmi == 2 or not m.interpolate)
                    for m in run.members))

    def clear(self, t, t1):
        """No native sample hit, time event or explicit member's step inside (t, t1)."""
        run = self.run
        for m in run.members:
            if m.done is not None:
                return False
        for e in run.native:
            if run.next_hit(e) < t1:
                return False
        for e in run.time_events:
            if e.block.next_time_event(t) < t1:
                return False
        return (run.method == run.driven.method and (bool(run.h_last) or run.method != "RK45")
                and not run.pieces)

    def run_pass(self, t, h, x, guess, pred):
        """(x at t + h, outputs z) of the pass from (t, x), the FMU outputs going towards
        the guess (None: extrapolated, to pred at t + h), or None: the Python pass runs
        (from the same saved state). Sets the run's drive to the pass's."""
        run, plan = self.run, self.run.plan
        if not self.clear(t, t + h):
            return None
        members = run.members
        if self._at != t:                       # the history: once per macro step
            self._at, self._history = t, self.history()
        states, dirty = self.fmu_states, self.dirty
        for k, m in enumerate(members):
            dirty[k] = m.dirty
            states[k] = m.saved.value if m.dirty else 0
        x = np.array(x, dtype=float)
        z = np.empty(run.idx.size)
        if guess is None:
            C = np.hstack([m.coefficients(1, t) for m in members])
        else:
            C = np.empty((4, run.idx.size))
        h_last = float(run.h_last or np.inf)
        ends = np.ascontiguousarray(pred if guess is None else guess, dtype=float)
        code = run_pass(float(t), float(h), x, h_last, C, guess is not None, run.driven.idx,
                        ends, *self._history,
                        self.z_ptr, self.tol, plan.fused.prog, plan.fused.B, plan.S,
                        run.driven.grid, run.grid_pos, run.grid is not None, *run.driven.args(),
                        self.times, self.states, self.node_x, self.node_S, self.cells, states,
                        dirty, self.interp, self.feed, self.in_index, self.in_ptr, z,
                        self.counts, self.last_h)
        if code != BAIL:                        # BAIL: no FMU touched (the native part's)
            for m in members:
                m.dirty = True
        if code != OK:
            return None
        self.ran += 1
        calls, steps, n, jacs = self.counts.tolist()
        run.driven.counts["compiled"] += NODES.size - 1
        run.steps += steps
        run._tally(calls, jacs)
        run.set_drive(t, C)
        for k in range(n):                      # the grid rows inside the step
            plan.continuous_outputs(self.times[k], self.states[k])
            run.record(self.times[k])
            if run.grid is not None:
                run.grid_pos += 1
        plan.S[:] = self.node_S[-1]
        run.h_last = float(self.last_h[0])
        for m in members:
            m.block._y = z[m.z].copy()
            if not m.iterates:
                m.done = z[m.z].copy()
        return x, z
