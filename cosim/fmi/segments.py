"""Co-Simulation FMUs with a native continuous part, all in compiled code: between the
FMUs' communication points the fused program's states are integrated by scipy's RK45
step for step (cosim.rk45), or, where the run's solver is ROS34PW2 or Rodas3, by the compiled
Rosenbrock methods of cosim.rosw (a W-method: its Jacobian and LU kept across the intervals)
or cosim.rodas (a new Jacobian every step); both L-stable: a stiff native part costs about one
step per interval, where RK45 is held to its stability limit. Each point's hits (held
outputs, the program's outputs, inputs, doStep, outputs: cosim.fmi.costep) run there too, so
a run costs no Python per communication step.

It is cosim.simulate's loop for such a plan (one of METHODS, no zero crossing, no step hook,
no other discrete block, no FMU in the program): the same intervals, first steps, output
grid (RK45's dense output; a Rosenbrock step ends at the grid points) or rows at every step,
and the same rows at the hits. It hands an
interval back to Python untouched (BAIL: Python integrates it, with its errors) where
scipy would fail, a state is not finite or steps stall; it returns at a time event of
another block (PAUSE), every BUDGET intervals, and as cosim.fmi.hits at a row not finite
or a step that did not end well.
"""
import numpy as np
from numba import carray, njit

from cosim import rk45, rodas, rosw
from cosim.rosw import METHODS   # the method by index (istate[STIFF])
from cosim import program as pg
from cosim.plan import CONST, CONT, DISC
from cosim.pointers import int_pointer

from . import costep, hits

DONE, ROOM, NOT_FINITE, FAILED, BAIL, PAUSE = range(6)
T, T_START, T_END, H_LAST, T_PAUSE, RTOL, ATOL, MAX_STEP, FLOOR = range(9)    # fstate
GRID_POS, N_ROWS, WHICH, CODE, HAS_GRID, NFEV, NJEV, STIFF = range(8)         # istate
BUDGET = 1 << 14                                      # intervals per call
RESERVE = 3           # rows kept free in an interval for those after it (grid before t, t)
STALL_COUNT = 10_000                                  # cosim.simulate's


@njit(cache=True)
def _output_row(t, x, prog, buf, S, log_index, times, rows, n):
    """The program's outputs at (t, x), then row n; whether it is finite."""
    pg.outputs(t, x, prog, buf)
    return hits._row(S, log_index, times, rows, n, t)


@njit(cache=True)
def run_segments(prog, buf, S, x, cells, period, offset, count, in_index, in_ptr, out_lo,
                 y_ptr, Y, U, log_index, grid, fstate, istate, times, rows, W, R, piv,
                 scratch, budget):
    """Intervals and hits from fstate[T] (states x, changed in place) on; returns one of
    the codes above (FAILED: istate[WHICH]'s step at fstate[T], istate[CODE] its code).
    istate[STIFF]: 1 Rodas3 steps (work R, piv, scratch: cosim.rodas), 2 ROS34PW2's
    (cosim.rosw: its Jacobian kept in R across steps and intervals), 0 RK45's (W)."""
    t, t_start, t_end, h_last = fstate[T], fstate[T_START], fstate[T_END], fstate[H_LAST]
    rtol, atol, max_step, floor = fstate[RTOL], fstate[ATOL], fstate[MAX_STEP], fstate[FLOOR]
    pos, n, cap, ng = istate[GRID_POS], istate[N_ROWS], times.size, grid.size
    has_grid, method = istate[HAS_GRID] != 0, istate[STIFF]
    stiff = method != 0
    nf, nx = cells.size, x.size
    hit = np.zeros(nf, dtype=np.bool_)
    y, y_old, xg = x.copy(), np.empty(nx), np.empty(nx)
    F = R[2 * nx:]                                    # the Rosenbrock rows past J and LU
    drive = rk45.no_drive(S)
    done, code = 0, DONE
    at_hit = False                    # buf holds the program's outputs at (t, x) from the hits
    while t < t_end - 1e-12 * max(1.0, t_end):
        t_stop = t_end
        for k in range(nf):
            t_stop = min(t_stop, t_start + offset[k] + count[k] * period[k])
        if t_stop >= fstate[T_PAUSE]:
            code = PAUSE
            break
        if done >= budget:
            code = ROOM
            break
        if not (t_stop > t and h_last > 0):
            code = BAIL
            break
        n0, pos0 = n, pos
        t_left = np.nextafter(t_stop, -np.inf)
        for i in range(nx):
            y[i] = x[i]
        f0 = F[rodas.F0] if stiff else W[0]
        if at_hit:                    # the outputs at (t, x) are in buf: the derivatives alone
            pg.derivatives_into(t, y, prog, buf, f0)
        elif stiff:
            rodas.rhs(t, y, t_left, prog, buf, f0)
        else:
            rk45.rhs(t, y, t_left, prog, buf, f0, drive)
        at_hit = False
        calls, jacs, ts, h_abs, small = 1, 0, t, min(h_last, t_stop - t), 0
        while code == DONE:
            if stiff:             # no dense output: a step ends at each grid point instead
                ok, t_new, h_abs, c, j = rosw.grid_step(method, ts, y, min(h_abs, max_step),
                                                        t_stop, grid, pos, has_grid, rtol, atol,
                                                        t_left, prog, buf, scratch, R, piv,
                                                        drive)
                jacs += j
            else:
                ok, t_new, h_abs, c = rk45.step(ts, y, h_abs, t_stop, max_step, rtol, atol,
                                                t_left, prog, buf, W, drive)
            calls += c
            if not ok:
                code = BAIL
                break
            t_old = ts
            ts = t_new
            new = F[rodas.Y_NEW] if stiff else W[rk45.Y_NEW]
            for i in range(nx):
                y_old[i] = y[i]
                y[i] = new[i]
                if not np.isfinite(y[i]):
                    code = BAIL
            h = t_new - t_old
            small = small + 1 if h < floor else 0
            if small > STALL_COUNT:
                code = BAIL
            last = t_new - t_stop >= 0 or t_new >= t_stop - 1e-12 * max(1.0, abs(t_stop))
            if code != DONE:
                break
            if stiff and not last:                    # f at the new point: the next step's
                rodas.rhs(t_new, y, t_left, prog, buf, F[rodas.F0])
                calls += 1
            if has_grid:
                use_dense = not stiff and pos < ng and grid[pos] <= t_new
                while pos < ng and (grid[pos] < t_new - 1e-12 or
                                    (not last and grid[pos] <= t_new + 1e-12)):
                    if n >= cap - RESERVE:
                        code = ROOM
                        break
                    if use_dense:
                        rk45.dense(grid[pos], t_old, t_new, y_old, W, xg)
                    else:
                        xg[:] = y
                    n += 1
                    pos += 1
                    if not _output_row(grid[pos - 1], xg, prog, buf, S, log_index, times,
                                       rows, n - 1):
                        code = NOT_FINITE
                        break
            elif not last:
                if n >= cap - RESERVE:
                    code = ROOM
                    break
                n += 1
                if not _output_row(t_new, y, prog, buf, S, log_index, times, rows, n - 1):
                    code = NOT_FINITE
            if last or code != DONE:
                break
            if not stiff:
                for i in range(nx):
                    W[0, i] = W[rk45.STAGES, i]
        if code == BAIL or code == ROOM:      # the interval again: nothing of it kept
            n, pos = n0, pos0
            break
        if code != DONE:
            break
        istate[NFEV] += calls
        istate[NJEV] += jacs
        for i in range(nx):
            x[i] = y[i]
        t, h_last = t_stop, (h_abs if stiff else h)       # Rosenbrock: its proposal carries on
        fstate[T], fstate[H_LAST] = t, h_last
        while has_grid and pos < ng and grid[pos] < t - 1e-12:        # the grid before the hits
            n += 1
            pos += 1
            if not _output_row(grid[pos - 1], x, prog, buf, S, log_index, times, rows, n - 1):
                code = NOT_FINITE
                break
        if code != DONE:
            break
        due = t + 1e-12 * max(1.0, t)
        for k in range(nf):
            hit[k] = t_start + offset[k] + count[k] * period[k] <= due
            if hit[k]:
                for i in range(y_ptr[k + 1] - y_ptr[k]):
                    S[out_lo[k] + i] = Y[y_ptr[k] + i]
        pg.outputs(t, x, prog, buf)
        for k in range(nf):
            if not hit[k]:
                continue
            for i in range(in_ptr[k], in_ptr[k + 1]):
                U[i] = S[in_index[i]]
            c = costep.step(carray(int_pointer(cells[k]), costep.CELL_SIZE), t, period[k],
                            U[in_ptr[k]:in_ptr[k + 1]], Y[y_ptr[k]:y_ptr[k + 1]])
            if c != costep.OK:
                istate[WHICH], istate[CODE] = k, c
                code = FAILED
                break
        if code == FAILED:
            break
        at_hit = True                 # costep wrote U and Y, not S: the outputs stay
        for k in range(nf):
            if hit[k]:
                count[k] += 1
        done += 1
        if not has_grid or (pos < ng and abs(grid[pos] - t) <= 1e-12):    # the row at t
            if has_grid:
                pos += 1
            n += 1
            if not hits._row(S, log_index, times, rows, n - 1, t):
                code = NOT_FINITE
                break
    fstate[T], fstate[H_LAST] = t, h_last
    istate[GRID_POS], istate[N_ROWS] = pos, n
    return code


class SegmentLoop(hits.HitLoop):
    """The compiled intervals and hits of one run (cosim.simulate.Run)."""

    def __init__(self, run, fmus, others, method):
        super().__init__(run, fmus)
        self.others = others                  # blocks with time events of their own
        n = run.plan.n_states
        self.method = method                  # between the points: one of METHODS
        self.W = np.zeros((rk45.WORK_ROWS, n) if method == "RK45" else (1, n))
        self.R, self.piv = rosw.method_work(method, n)
        self.scratch = run.plan.fused._scratch()
        self.cap = 4096

    def run(self, t, x, h_last, hit_count):
        """From (t, x), h_last the last step (s; None: none yet, Rosenbrock only): (t, x,
        h_last, bailed) where it stopped: bailed, Python integrates the next interval (the
        states x are updated in place). ROS34PW2 takes a new Jacobian at the first step (the
        states may have jumped in Python since the last call)."""
        run, blocks, fused = self.run_, [e.block for e in self.fmus], self.run_.plan.fused
        count = np.array([hit_count[e] for e in self.fmus], dtype=np.int64)
        Y = np.concatenate([np.asarray(b._y, dtype=float) for b in blocks] + [np.zeros(0)])
        grid = run.grid if run.grid is not None else np.zeros(0)
        pause = min([e.block.next_time_event(t) for e in self.others], default=np.inf)
        fstate = np.array([t, run.t_start, run.t_end, np.inf if h_last is None else h_last,
                           pause, run.rtol, run.atol, run.max_step,
                           1e-10 * max(1.0, abs(run.t_start), run.t_end)])
        istate = np.array([run.grid_pos, 0, 0, 0, run.grid is not None, 0, 0,
                           METHODS.index(self.method)], dtype=np.int64)
        if self.method == "ROS34PW2":
            rosw.forget(self.R)
        index = np.ascontiguousarray(run.log_index, dtype=np.int64)
        run.info["hits"] = "compiled"
        run.info["between_points"] = "compiled " + self.method
        while True:
            t_before = fstate[T]
            times, rows = run.rows.space(self.cap)
            istate[N_ROWS], istate[NFEV], istate[NJEV] = 0, 0, 0
            try:
                code = run_segments(fused.prog, fused.B, run.plan.S, x, self.cells, self.period,
                                    self.offset, count, self.in_index, self.in_ptr, self.out_lo,
                                    self.y_ptr, Y, self.U, index, grid, fstate, istate, times,
                                    rows, self.W, self.R, self.piv, self.scratch, BUDGET)
            finally:            # also on Ctrl-C, raised as the call returns: the rows it filled
                run.rows.commit(int(istate[N_ROWS]))
            n = int(istate[N_ROWS])
            run.grid_pos = int(istate[GRID_POS])
            run._tally(int(istate[NFEV]), int(istate[NJEV]))
            self._held(Y)
            for e, k in zip(self.fmus, count):
                hit_count[e] = int(k)
            if run.bar is not None:
                run.bar.update(fstate[T] - run.t_start - run.bar.n)
            if code == NOT_FINITE:
                run._not_finite(times[n - 1], rows[n - 1])
            if code == FAILED:
                self._failed(int(istate[WHICH]), float(fstate[T]), int(istate[CODE]))
            if code == ROOM and fstate[T] == t_before:
                self.cap *= 2                      # an interval with more rows than a call's
            if code in (DONE, BAIL, PAUSE):
                return float(fstate[T]), x, float(fstate[H_LAST]), code != DONE


def segment_loop(run, method):
    """The compiled intervals and hits of the run, or None where its plan is not one of
    METHODS over a fused program of native blocks (no zero crossing, step hook or drive) with
    compiled Co-Simulation FMUs and constants as its other blocks."""
    plan = run.plan
    if method not in METHODS or not takes_segments(run):
        return None
    others = [e for e in run.time_events if e.kind != DISC]
    return SegmentLoop(run, plan.discrete, others, method)


def takes_segments(run):
    """Whether the run's plan can run in this loop (see segment_loop)."""
    plan = run.plan
    if plan.fused is None or plan.fused.checks or not plan.n_states \
            or plan.n_zero_crossings or run.step_hooks or plan.drive is not None \
            or not plan.discrete or np.ndim(run.atol) or np.ndim(run.rtol) \
            or not run.rtol >= 100 * np.finfo(float).eps:
        return False
    for e in plan.entries:
        b = e.block
        if e.kind == DISC and (getattr(b, "_cs", None) is None or b._initializing
                               or e.ds.stop > e.ds.start):
            return False
        if e.kind not in (CONT, DISC, CONST):
            return False
    return True


def compile_loops(plan):
    """Compile the compiled step, the hit loop and this loop for the arrays a run passes
    them (cosim precompile), with no FMU and at the end time: nothing runs. plan: a fused
    plan with states."""
    from numba import types
    vector = types.float64[::1]
    costep.step.compile((types.int64[::1], types.float64, types.float64, vector, vector))
    ints, floats, no = np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros(0)
    none = np.zeros(0, dtype=np.int64)
    fstate = np.array([1.0, 0.0, 1.0, 0.1, np.inf, 1e-3, 1e-6, np.inf, 1e-10])
    rows = np.zeros((1, 1))
    hits.run_hits(none, no, no, none, none, ints, none, ints, no, no, plan.S, ints, no,
                  fstate[:3].copy(), np.zeros(5, dtype=np.int64), floats, rows, 1)
    R, piv = rodas.work(plan.n_states)
    run_segments(plan.fused.prog, plan.fused.B, plan.S, plan.x0.copy(), none, no, no, none,
                 none, ints, none, ints, no, no, ints, no, fstate, np.zeros(8, dtype=np.int64),
                 floats, rows, np.zeros((rk45.WORK_ROWS, plan.n_states)), R, piv,
                 plan.fused._scratch(), 1)
