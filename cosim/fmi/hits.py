"""The compiled hit loop: a plan of Co-Simulation FMUs alone (each on the compiled path,
cosim.fmi.costep; constants allowed; no continuous block, state or zero crossing) runs its
sample hits after the start time in one compiled loop, with no Python per communication
step.

It is cosim.simulate's loop for such a plan, step for step: the next hit time, the grid
rows before it, every due FMU's held outputs into S, then each one's inputs, doStep and
outputs (in the plan's order), the row at the hit, the grid up to t_end at the end. It
returns to Python every BUDGET hits (an interrupt is seen there), when its row buffer is
full, at a row that is not finite and at a step that did not end well; Python then does
what the engine does (SimulationError, the fmpy path's FMUError, Terminate).
"""
import numpy as np
from numba import carray, njit

from cosim.plan import CONST, DISC
from cosim.pointers import int_pointer

from . import costep

DONE, ROOM, NOT_FINITE, FAILED = range(4)
T, T_START, T_END = range(3)                             # fstate
GRID_POS, N_ROWS, WHICH, CODE, HAS_GRID = range(5)       # istate
BUDGET = 1 << 16                                         # hits per call
FINITE = float(np.finfo(np.float64).max)    # |v| <= FINITE: v is finite


@njit(cache=True)
def _row(S, log_index, times, rows, n, t, bound=FINITE):
    """Row n = S[log_index] at t; whether every value is within +-bound (default: finite;
    cosim.fmi.macro gives cosim.overflow's bound)."""
    times[n] = t
    ok = True
    for j in range(log_index.size):
        v = S[log_index[j]]
        rows[n, j] = v
        if not abs(v) <= bound:
            ok = False
    return ok


@njit(cache=True)
def run_hits(cells, period, offset, count, in_index, in_ptr, out_lo, y_ptr, Y, U, S, log_index,
             grid, fstate, istate, times, rows, budget):
    """Hits from fstate[T] on, rows into times/rows from istate[N_ROWS]; returns DONE, ROOM
    (budget spent or rows full), NOT_FINITE (the last row) or FAILED (istate[WHICH]'s step,
    at fstate[T], istate[CODE] its code)."""
    t, t_start, t_end = fstate[T], fstate[T_START], fstate[T_END]
    pos, n, cap, ng = istate[GRID_POS], istate[N_ROWS], times.size, grid.size
    has_grid = istate[HAS_GRID] != 0
    nf = cells.size
    hit = np.zeros(nf, dtype=np.bool_)
    done = 0
    code = DONE
    while t < t_end - 1e-12 * max(1.0, t_end):
        t_stop = t_end
        for k in range(nf):
            t_stop = min(t_stop, t_start + offset[k] + count[k] * period[k])
        need = 1
        if has_grid:
            q = pos
            while q < ng and grid[q] < t_stop - 1e-12:
                q += 1
            need += q - pos
        if done >= budget or n + need > cap:
            code = ROOM
            break
        t = t_stop
        bad = False
        while has_grid and pos < ng and grid[pos] < t - 1e-12:       # the grid before the hits
            bad = not _row(S, log_index, times, rows, n, grid[pos])
            n += 1
            pos += 1
            if bad:
                break
        if bad:
            code = NOT_FINITE
            break
        due = t + 1e-12 * max(1.0, t)
        for k in range(nf):
            hit[k] = t_start + offset[k] + count[k] * period[k] <= due
            if hit[k]:                                                # the held outputs
                for i in range(y_ptr[k + 1] - y_ptr[k]):
                    S[out_lo[k] + i] = Y[y_ptr[k] + i]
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
        for k in range(nf):
            if hit[k]:
                count[k] += 1
        done += 1
        if not has_grid or (pos < ng and abs(grid[pos] - t) <= 1e-12):    # the row at t
            if has_grid:
                pos += 1
            n += 1
            if not _row(S, log_index, times, rows, n - 1, t):
                code = NOT_FINITE
                break
    if code == DONE and has_grid:                                     # the grid up to t_end
        if n + ng - pos > cap:
            code = ROOM
        while code == DONE and pos < ng and grid[pos] <= t_end + 1e-12:
            n += 1
            pos += 1
            if not _row(S, log_index, times, rows, n - 1, grid[pos - 1]):
                code = NOT_FINITE
    fstate[T] = t
    istate[GRID_POS], istate[N_ROWS] = pos, n
    return code


class HitLoop:
    """The compiled hit loop of one run (cosim.simulate.Run) over its CS FMUs."""

    def __init__(self, run, fmus):
        self.run_, self.fmus = run, fmus
        blocks = [e.block for e in fmus]
        self.cells = np.array([b._cs.cell.ctypes.data for b in blocks], dtype=np.int64)
        self.period = np.array([e.period for e in fmus])
        self.offset = np.array([e.offset for e in fmus])
        ins = [np.concatenate([np.arange(v.start, v.stop) if isinstance(v, slice) else v
                               for v in e.in_views]) if e.in_views else np.zeros(0)
               for e in fmus]
        self.in_ptr = np.cumsum([0] + [i.size for i in ins]).astype(np.int64)
        self.in_index = (np.concatenate(ins) if ins else np.zeros(0)).astype(np.int64)
        self.out_lo = np.array([e.out_slices[0].start if e.out_slices else 0 for e in fmus],
                               dtype=np.int64)
        sizes = [b._cs.y.size for b in blocks]
        self.y_ptr = np.cumsum([0] + sizes).astype(np.int64)
        self.U = np.zeros(self.in_index.size)
        for b in blocks:
            b._cs.cell[costep.NO_SET_PRIOR] = 1

    def run(self, t, hit_count):
        """The hits after t (hit_count: the engine's counts so far) up to the end of the run."""
        run, blocks = self.run_, [e.block for e in self.fmus]
        count = np.array([hit_count[e] for e in self.fmus], dtype=np.int64)
        Y = np.concatenate([np.asarray(b._y, dtype=float) for b in blocks] + [np.zeros(0)])
        grid = run.grid if run.grid is not None else np.zeros(0)
        fstate = np.array([t, run.t_start, run.t_end])
        istate = np.array([run.grid_pos, 0, 0, 0, run.grid is not None], dtype=np.int64)
        index = np.ascontiguousarray(run.log_index, dtype=np.int64)
        run.info["hits"] = "compiled"
        while True:
            cap = grid.size - run.grid_pos + 1 if run.grid is not None else BUDGET + 1
            times, rows = run.rows.space(cap)
            istate[N_ROWS] = 0
            try:
                code = run_hits(self.cells, self.period, self.offset, count, self.in_index,
                                self.in_ptr, self.out_lo, self.y_ptr, Y, self.U, run.plan.S,
                                index, grid, fstate, istate, times, rows, BUDGET)
            finally:            # also on Ctrl-C, raised as the call returns: the rows it filled
                run.rows.commit(int(istate[N_ROWS]))
            n = int(istate[N_ROWS])
            run.grid_pos = int(istate[GRID_POS])
            self._held(Y)
            if run.bar is not None:
                run.bar.update(fstate[T] - run.t_start - run.bar.n)
            if code == NOT_FINITE:
                run._not_finite(times[n - 1], rows[n - 1])
            if code == FAILED:
                self._failed(int(istate[WHICH]), float(fstate[T]), int(istate[CODE]))
            if code == DONE:
                return

    def _failed(self, k, t, code):
        """FMU k's step from t did not end well: the fmpy path's error, or Terminate."""
        block = self.fmus[k].block
        block._stepped(t, block._cs.finish(block._running(), t, block.h, code))

    def _held(self, Y):
        """Each FMU's held outputs (the block's _y) from the loop's."""
        for k, e in enumerate(self.fmus):
            e.block._y = Y[self.y_ptr[k]:self.y_ptr[k + 1]].copy()


def hit_loop(run):
    """The compiled hit loop of the run, or None when its plan has more than compiled
    Co-Simulation FMUs and constants, or needs every step (states, crossings, hooks)."""
    plan = run.plan
    if plan.n_states or plan.n_zero_crossings or run.step_hooks or plan.drive is not None \
            or plan.cont or not plan.discrete:
        return None
    for e in plan.entries:
        b = e.block
        if e.kind == CONST:
            continue
        if e.kind != DISC or getattr(b, "_cs", None) is None or b._initializing \
                or e.ds.stop > e.ds.start:
            return None
    return HitLoop(run, plan.discrete)
