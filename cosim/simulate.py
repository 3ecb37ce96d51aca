"""The simulation loop: scipy's ODE solvers stepped over the plan's flat state vector.

Integration stops at every sample hit of a discrete block, at time events and
at zero crossings (located on the solver's dense output), handles them, and
goes on. Signals are recorded at every solver step, or on an output grid.
"""
import logging
import math
import numbers
import sys

import numpy as np

from .block import Block
from .diagram import MAX_ROWS, Subsystem, setting_error
from .errors import CosimError, Interrupted, SimulationError, Terminate
from .events import after_event, crossed
from .initial import start_outputs
from .modes import (explicit_refusal, fastest_mode, fastest_owner, mode_sizes, stability_limit,
                    stiffness_ratio)
from .overflow import bounded, first, what
from .plan import Plan
from .recording import GRID_ROWS_AT_ONCE, Recording, output_grid
from .result import Result, column_lookup
from .retry import integrate_retrying
from .stepping import IMPLICIT, STALL_COUNT, STALL_FLOOR, ScipySteps

log = logging.getLogger("cosim")

ROSENBROCK = ("ROS34PW2", "Rodas3")     # the compiled segment loop's only (cosim.fmi.segments)
RODAS_FALLBACK = "Radau"   # a ROSENBROCK one where the segment loop cannot take an interval
STIFF_LIMIT = 2e4      # |lambda|max * duration above which a diagram counts as stiff ...
STIFF_RATIO = 500      # ... when its fastest mode is also this many times its slowest
ZERO_CROSSING_STEPS = 50   # with zero crossings and no max_step: steps of at most t_end / this
SPARSE_MIN = 48        # states from which a structured (banded or sparse) Jacobian pays off
STIFF_CHECK = 10       # auto's explicit solver looks at the modes again after 10, 100, ... steps


def simulate(diagram, t_end=None, progress=False, plan=None, **options):
    """Simulate a Diagram from t_start to t_end (the stop time, s); options: t_start (s),
    solver, rtol, atol, max_step, output_interval, fast, coupling (of Co-Simulation FMUs: a
    scheme name, a table or a cosim.fmi.coupling.Coupling), force_solver (True: an explicit
    solver runs on a stiff diagram instead of being refused)."""
    settings = diagram.settings
    unknown = set(options) - {"t_start", "solver", "rtol", "atol", "max_step", "output_interval",
                              "fast", "coupling", "force_solver"}
    if unknown:
        raise CosimError(f"unknown simulation option '{sorted(unknown)[0]}'")
    fast = options.pop("fast", None)
    coupling = options.pop("coupling", settings.coupling)
    if coupling is not None:        # the rule of the file and the command line, for Python too
        from .fmi.coupling import parse
        coupling = parse(coupling)
    opts = {k: options.get(k, getattr(settings, k)) for k in
            ("t_start", "solver", "rtol", "atol", "max_step", "output_interval", "force_solver")}
    t_end = settings.t_end if t_end is None else t_end
    for key, value in (("t_end", t_end), *opts.items()):
        if key not in ("solver", "force_solver") and value is not None and not isinstance(
                value, numbers.Real):
            raise CosimError(f"'{key}' must be a number, got {value!r}")
        problem = setting_error(key, value)
        if problem:
            raise CosimError(problem)
    t_end, opts["t_start"] = float(t_end), float(opts["t_start"] or 0.0)
    duration = t_end - opts["t_start"]
    if not duration > 0:
        raise CosimError(f"'t_end' ({t_end:g} s, the stop time) must be after 't_start' "
                         f"({opts['t_start']:g} s)")
    if opts["output_interval"] and duration / opts["output_interval"] > MAX_ROWS:
        raise CosimError(f"'output_interval' {opts['output_interval']:g} s gives "
                         f"{duration / opts['output_interval']:.3g} rows over {duration:g} s "
                         f"(at most {MAX_ROWS})")
    if plan is not None:
        return _run(plan, t_end, coupling, progress, opts)
    key, plan = _reusable_plan(diagram, fast)
    result = _run(plan, t_end, coupling, progress, opts)
    diagram._last_plan = key, plan          # after a run that ended well: the next may reuse it
    return result


def _run(plan, t_end, coupling, progress, opts):
    _check_sample_times(plan, t_end - opts["t_start"])
    for kind in dict.fromkeys(type(e.block) for e in plan.entries):
        master = getattr(kind, "master_run", None)       # a block type with its own master
        run = master(plan, t_end, coupling, progress=progress, **opts) if master else None
        if run is not None:
            return run.run()
    return Run(plan, t_end, progress=progress, **opts).run()


def _compiled_loop(run, name, *args):
    """A block type's compiled loop `name` over the run's hits (Co-Simulation FMUs: their
    hits alone, or with the intervals between them), or None."""
    for kind in dict.fromkeys(type(e.block) for e in run.plan.entries):
        make = getattr(kind, name, None)
        loop = make(run, *args) if make else None
        if loop is not None:
            return loop
    return None


def _reusable_plan(diagram, fast):
    """(key, plan): the plan of the diagram's last run when nothing it was built from has
    changed since (the same blocks, wires, logged signals and fast setting; the kernels'
    parameters and initial discrete states are read again), else a new one.

    The plan is taken from the diagram while it runs, so a simulation running at the same
    time in another thread builds its own."""
    key = (diagram.settings.fast if fast is None else fast, _structure_key(diagram))
    last = diagram.__dict__.pop("_last_plan", None)
    if last is None or last[0] != key or not last[1].reread_parameters():
        return key, Plan(diagram, fast=fast)
    return key, last[1]


def _structure_key(diagram):
    """What a plan is built from: the diagram's blocks (each by identity, with its kernel,
    sample time, states and port sizes; a subsystem's inside too), its wires, logged and
    unused outputs, inports and outports."""
    blocks = tuple((name, id(b), id(b._kernel), b.sample_time, b.n_states,
                    tuple(p.size for p in b.inputs), tuple(p.size for p in b.outputs),
                    _structure_key(b.diagram) if isinstance(b, Subsystem) else None)
                   for name, b in diagram.blocks.items())
    return (blocks, tuple((c.src, c.dst) for c in diagram.connections), tuple(diagram.logged),
            tuple(diagram.unused), tuple((name, tuple(refs)) for name, refs in
                                         diagram.inports.items()),
            tuple(diagram.outports.items()))


MAX_HITS = 10**8        # sample hits of one block in a run


def _check_sample_times(plan, t_end):
    """CosimError for a sample time that is not finite or would take more than MAX_HITS hits
    over a run of t_end seconds."""
    for e in plan.discrete:
        where = f"block '{e.name}': sample time"
        if not (math.isfinite(e.period) and e.period > 0 and math.isfinite(e.offset)
                and e.offset >= 0):
            raise CosimError(f"{where}: period must be finite and > 0 and offset finite and >= 0, "
                             f"got period {e.period}, offset {e.offset}")
        if t_end / e.period > MAX_HITS:
            raise CosimError(f"{where}: period {e.period:g} s gives {t_end / e.period:.3g} sample "
                             f"hits over {t_end:g} s (at most {MAX_HITS})")


def _recorded(plan):
    """(column names, their indices in S, units, the Result's column lookup) of the logged
    signals, found once per plan."""
    if plan.recorded is None:
        columns, index, units = plan.log_layout()
        plan.recorded = columns, index, units, column_lookup(columns)
    return plan.recorded


class Run(ScipySteps):
    """One simulation of a plan from t_start to t_end (s)."""

    def __init__(self, plan, t_end, solver, rtol, atol, max_step, output_interval, progress,
                 force_solver=False, t_start=0.0):
        self.plan, self.t_end, self.t_start = plan, t_end, t_start
        self.duration = t_end - t_start
        self.force_solver = force_solver
        self.rtol, self.atol = rtol, atol
        self.max_step = max_step if max_step and max_step > 0 else np.inf
        if not np.isfinite(self.max_step) and plan.n_zero_crossings and plan.n_states:
            # crossings are seen at step ends: a step over two of them misses both (LSODA
            # stepped over a whole period of a sine); Simulink's default: a 50th of the run
            self.max_step = self.duration / ZERO_CROSSING_STEPS
        self.grid = output_grid(t_start, t_end, output_interval) if output_interval else None
        self.grid_pos = 0
        self.progress = progress
        self.method = solver
        self.auto = solver == "auto"      # auto's choice: a failing solver may give way (retry)
        self.steps, self.stiff_check = 0, STIFF_CHECK     # steps taken, the next look at them
        self.columns, self.log_index, self.units, self.lookup = _recorded(plan)
        self.rows = Recording(len(self.columns), 256 if self.grid is None else
                              min(len(self.grid), GRID_ROWS_AT_ONCE))
        self.info = {}
        self.cvode = None                 # solver CVODE: its loop (cosim.cvode_loop)
        self.rk45 = None                  # RK45's compiled loop, or why it cannot run
        self.step_hooks = [e for e in plan.entries if e.block.wants_step_completed]
        self.time_events = [e for e in plan.entries
                            if type(e.block).next_time_event is not Block.next_time_event]
        paths = {e.name: e.block.call_path(plan.fused is not None) for e in plan.entries
                 if hasattr(e.block, "call_path")}     # FMUs: compiled, or through fmpy
        if paths:
            self.info["fmu_calls"] = paths
            for name, path in paths.items():
                log.info("block '%s': FMU calls %s", name, path)
        sources = {e.name: e.block.jacobian_source() for e in plan.entries
                   if hasattr(e.block, "jacobian_source")}
        if any(sources.values()):
            self.info["fmu_jacobian"] = {name: s for name, s in sources.items() if s}

    # -- recording ----------------------------------------------------------------------
    def record(self, t):
        row = self.plan.S[self.log_index]
        self.rows.append(t, row)
        if not bounded(row):
            self._not_finite(t, row)

    def _not_finite(self, t, row):
        """SimulationError for the first logged signal of the row (recorded at t) that is not
        finite or overflows (cosim.overflow)."""
        k = first(row)
        bad = self.columns[k]
        raise SimulationError(f"signal '{bad}' {what(row[k])} at t = {t:.6g} s "
                              f"(block '{bad.split('.')[0]}')", self.result())

    def record_grid(self, t_to, x_at, inclusive):
        """Record grid points up to t_to using x_at(times) for the states there (a dense
        output, called once with all of them; or a function of t giving one state for all)."""
        if self.grid is None:
            return
        g, lo = self.grid, self.grid_pos
        hi = max(lo, int(np.searchsorted(g, t_to + 1e-12, side="right") if inclusive else
                         np.searchsorted(g, t_to - 1e-12, side="left")))
        if hi == lo:
            return
        times = g[lo:hi]
        X = np.asarray(x_at(times), dtype=float)
        X = np.broadcast_to(X, (hi - lo, X.size)) if X.ndim == 1 else X.T
        plan = self.plan
        if plan.fused is not None and plan.drive is None:
            at, rows = self.rows.space(hi - lo)
            at[:] = times
            plan.fused.output_rows(at, np.ascontiguousarray(X), self.log_index, rows)
            self._commit(at, rows)
            self.grid_pos = hi
            return
        for tg, x in zip(times, X):
            plan.continuous_outputs(tg, x)
            self.record(tg)
            self.grid_pos += 1

    def _commit(self, at, rows):
        """Count the rows filled into the recording's space (times `at`): all of them, or
        those up to the first one not finite, which ends the run."""
        if bounded(rows):
            self.rows.commit(len(at))
            return
        k = first(rows) // rows.shape[1]
        self.rows.commit(k + 1)
        self._not_finite(at[k], rows[k])

    def record_point(self, t):
        """Record at a major time: always without a grid, else only on grid points."""
        if self.grid is None:
            self.record(t)
        elif self.grid_pos < len(self.grid) and abs(self.grid[self.grid_pos] - t) <= 1e-12:
            self.record(t)
            self.grid_pos += 1

    def result(self):
        times, data = self.rows.arrays()
        return Result(times, self.columns, data, self.units, self.info, self.lookup)

    # -- the loop -----------------------------------------------------------------------
    def run(self):
        plan = self.plan
        plan.d[:] = plan.d0
        plan.S[:] = 0.0          # a plan run again must not start from the last run's held outputs
        started = []
        self.bar = None
        try:
            for e in plan.entries:
                if hasattr(e.block, "experiment"):      # FMUs: setupExperiment's values
                    e.block.experiment(self.t_start, self.t_end, self.rtol)
                e.block.initialize(self.t_start)
                started.append(e)
            self._loop()
        except Terminate as stop:
            self._terminated(stop)
        except SimulationError:
            raise
        except CosimError as exc:
            raise SimulationError(str(exc), self.result()) from exc
        except KeyboardInterrupt:
            t = self.rows.last_time()
            raise Interrupted(f"interrupted at t = {t:.6g} s", self.result()) from None
        finally:
            if self.bar is not None:
                self.bar.close()
            errors = []
            for e in reversed(started):
                try:
                    e.block.finalize()
                except Exception as exc:        # keep finalizing the others
                    errors.append(f"block '{e.name}': {exc}")
            if errors:
                log.warning("finalize failed: %s", "; ".join(errors))
        return self.result()

    def _terminated(self, stop):
        """End at a block's request: a notice, and the rows up to its end time."""
        log.warning("notice: %s", stop)
        if not len(self.rows) or self.rows.last_time() < stop.at - 1e-12:
            self.record(stop.at)
        if stop.t > stop.at + 1e-12:
            e = next(e for e in self.plan.entries if e.block is stop.block)
            e.write(self.plan.S, e.block.output(stop.t, e.block.x0, self.plan.d[e.ds],
                                                e.inputs(self.plan.S)))
            self.record(stop.t)
        self.info["terminated"] = {"block": stop.block.name, "t": stop.t}

    def _loop(self):
        plan, t_end = self.plan, self.t_end
        t, x = self.t_start, plan.initial_state()
        hit_count = {e: 0 for e in plan.discrete}

        def next_hit(e):
            return self.t_start + e.offset + hit_count[e] * e.period

        def due(t_now):
            return [e for e in plan.discrete if next_hit(e) <= t_now + 1e-12 * max(1.0, t_now)]

        hits = due(t)
        start_outputs(plan, t, x, hits)         # every input at t0 known: FMUs leave
        for e in plan.entries:                  # initialization
            if hasattr(e.block, "leave_initialization"):
                e.block.leave_initialization(t, e.inputs(plan.S))
        x = plan.initial_state()
        plan.major_step(t, x, hits, first=True)
        for e in hits:
            hit_count[e] += 1
        self.record_point(t)
        method = self._choose_method(x)
        if self.progress:          # after the first evaluations, which load or compile the plan
            self.bar = bar = _progress(self.duration)
        else:
            bar = None
        z_prev = plan.zero_crossings(t, x) if plan.n_zero_crossings else None
        h_last = None
        floor, stalled = STALL_FLOOR * max(1.0, abs(self.t_start), t_end), 0
        if (hit_loop := _compiled_loop(self, "hit_loop")) is not None:  # hits alone, compiled
            return hit_loop.run(t, hit_count)
        segments, python_at = _compiled_loop(self, "segment_loop", method), None
        while t < t_end - 1e-12 * max(1.0, t_end):
            if segments is not None and (h_last is not None or segments.method != "RK45") \
                    and t != python_at:
                t, x, h_last, python = segments.run(t, x, h_last, hit_count)   # intervals and
                python_at = t if python else None                             # hits, compiled
                continue
            t_before = t
            t_stop = t_end
            for e in plan.discrete:
                t_stop = min(t_stop, next_hit(e))
            for e in self.time_events:
                t_stop = min(t_stop, e.block.next_time_event(t))
            if plan.n_states == 0 and not (plan.n_zero_crossings or self.step_hooks):
                t, event = t_stop, False
            elif (segment := self.whole_segments(method) and
                  self._integrate_segment(t, x, t_stop)):
                (t, x), event = segment, False
            elif method in ROSENBROCK:   # an interval the compiled loop handed back: Radau's
                self.info["intervals_by_" + RODAS_FALLBACK] = \
                    self.info.get("intervals_by_" + RODAS_FALLBACK, 0) + 1
                (t, x, z_prev, h_last, event), _ = integrate_retrying(
                    self, RODAS_FALLBACK, t, x, t_stop, z_prev, h_last, bar)
            else:       # stepped here; also a whole segment that went not finite: where and why
                (t, x, z_prev, h_last, event), method = integrate_retrying(
                    self, method, t, x, t_stop, z_prev, h_last, bar)
            if not event:
                self.record_grid(t, lambda s: x, inclusive=False)   # before the hits at t
                hits = due(t)
                plan.major_step(t, x, hits)
                for e in hits:
                    hit_count[e] += 1
                if plan.n_zero_crossings:
                    x, z_prev = self._events_at(t, x, z_prev)
                self.record_point(t)      # the right limit: after the events at t
            if bar is not None:
                bar.update(t - self.t_start - bar.n)
            stalled = stalled + 1 if t - t_before < floor else 0
            if stalled > STALL_COUNT // 10:          # events or hits that do not advance time
                raise SimulationError(f"no progress at t = {t:.6g} s: {stalled} events in a row "
                                      f"less than {floor:.3g} s apart{_chatter(plan, t, x)}",
                                      self.result())
        self.record_grid(t_end, lambda s: x, inclusive=True)

    def _events_at(self, t, x, z_left):
        """Zero crossings that change sign at t itself (a time event, a discrete input
        changed by the hits at t) are events at t: handled before t is recorded."""
        plan = self.plan
        z = plan.zero_crossings(t, x)
        fired = crossed(z_left, z) if z_left is not None else np.zeros(z.size, dtype=bool)
        if fired.any():
            x = plan.events(t, x, fired)
            plan.major_step(t, x, [])
            _, x, z = after_event(plan, t, x)
        return x, z

    def whole_segments(self, method):
        """True when a segment can run in ODEPACK's own loop: LSODA, an output grid, and no
        zero crossings or step hooks that need every step."""
        return (method == "LSODA" and self.grid is not None and not self.plan.n_zero_crossings
                and not self.step_hooks)

    def structure(self, method):
        """How the solver gets the Jacobian: "banded" (LSODA) or "sparse" (BDF, Radau) when
        the fused plan's structure is much thinner than a dense matrix, else "dense"."""
        fused, n = self.plan.fused, self.plan.n_states
        if fused is None or n < SPARSE_MIN:
            return "dense"
        if method == "LSODA" and sum(fused.band) + 1 <= n // 3:
            return "banded"
        if method in ("BDF", "Radau") and fused.pattern[0].size <= n * n // 4:
            return "sparse"
        return "dense"

    def _tally(self, rhs_calls, jacobians, steps=None):
        """Add a segment's solver work to the result's info (steps: where the solver counts them)."""
        counts = {"rhs_evaluations": rhs_calls, "jacobian_evaluations": jacobians}
        if steps is not None:
            counts["steps"] = steps
        for key, n in counts.items():
            self.info[key] = self.info.get(key, 0) + int(n)

    def _stiff(self, sizes, duration=None):
        """Stiff: the fastest mode (sizes: the |eigenvalues|, 1/s, sorted) is fast over the
        run (lam t_end > STIFF_LIMIT; duration: the run's, or the rest of it) and against
        the slowest mode the run must follow (STIFF_RATIO)."""
        duration = duration or self.duration
        return (fastest_mode(sizes) * duration > STIFF_LIMIT
                and stiffness_ratio(sizes, duration) > STIFF_RATIO)

    def _stiff_segments(self, sizes):
        """Stiff between communication points over the whole run: stiff as `_stiff` says, or
        a fastest mode fast over the run (lam t_end > STIFF_LIMIT) that holds RK45's steps
        below the shortest communication step (lam period > its stability limit)."""
        lam = fastest_mode(sizes)
        period = min(e.period for e in self.plan.discrete)
        return self._stiff(sizes) or (lam * self.duration > STIFF_LIMIT
                                      and lam * period > stability_limit("RK45"))

    def _choose_method(self, x0):
        """The solver: auto's choice, or the one set; an explicit one on a stiff diagram
        (`_stiff`: a long run of a non-stiff diagram is not stiff) is refused before
        integrating unless force_solver is set.

        auto is RK45, or on a stiff diagram `stiff_method`'s: LSODA, or CVODE where the plan
        has zero crossings or step hooks, all compiled (cosim.cvode_loop, no Python per step);
        ROS34PW2 (compiled, between the communication points of Co-Simulation FMUs, its
        Jacobian kept across them) where the compiled segment loop can run and the native
        part is stiff over the whole run (`_stiff_segments`). ROS34PW2 or Rodas3 where that
        loop cannot run is Radau (the result's info says why)."""
        method = self.method
        segments = self.rosenbrock_between()
        if method in ROSENBROCK and not segments:
            self.info["fallback"] = (f"{method} runs between the communication points of "
                                     f"compiled Co-Simulation FMUs only: {RODAS_FALLBACK}")
            log.info("solver %s: the plan has no compiled segment loop, using %s", method,
                     RODAS_FALLBACK)
            method = RODAS_FALLBACK
        if method == "auto" or (method not in IMPLICIT and self.plan.n_states
                                and not self.force_solver):
            sizes = (mode_sizes(self.plan, x0, self.t_start) if self.plan.n_states
                     else np.zeros(0))
            lam = self.info["fastest_mode"] = fastest_mode(sizes)
            if method == "auto":
                method = "RK45"
                if segments and self._stiff_segments(sizes):
                    method = "ROS34PW2"
                    log.info("native part stiff between the communication points (fastest "
                             "mode %.3g 1/s): using ROS34PW2", lam)
                elif self._stiff(sizes):
                    method = self.stiff_method()
                    log.info("diagram is stiff (fastest mode %.3g 1/s over %.3g s): using %s "
                             "(set solver to override)", lam, self.duration, method)
            elif self._stiff(sizes):
                owner = fastest_owner(self.plan, x0, self.t_start)
                raise SimulationError(explicit_refusal(method, lam, self.duration, owner))
        self.note_method(method)
        return method

    def rosenbrock_between(self):
        """True where ROSENBROCK's methods can run between the communication points (the
        compiled segment loop)."""
        return bool(self.plan.n_states) and _compiled_loop(self, "takes_segments") is not None

    def stiff_method(self):
        """auto's solver for a stiff diagram: CVODE where the plan has zero crossings or
        step hooks and CVODE takes them in compiled code (cosim.cvode_loop.reason finds
        nothing against it; scipy's LSODA would return to Python every step), else LSODA
        (in ODEPACK's own loop without them)."""
        if not (self.plan.n_zero_crossings or self.step_hooks) or self.plan.fused is None:
            return "LSODA"
        from .cvode_loop import reason
        return "LSODA" if reason(self) else "CVODE"

    def note_method(self, method):
        """Say in the result's info which solver runs, and how it gets the Jacobian."""
        self.info["solver"] = method
        if method in IMPLICIT:
            self.info["jacobian"] = ("exact, " if self.plan.fused is not None else "") + \
                self.structure(method)


def _chatter(plan, t, x):
    """Which block's zero crossing sits at zero: the one that chatters."""
    try:
        z = np.abs(plan.zero_crossings(t, x))
        i = int(np.argmin(z))
        for e in plan.entries:
            if e.zs.start <= i < e.zs.stop:
                return f" (block '{e.name}' chatters: its zero crossing keeps firing)"
    except Exception:
        pass
    return ""


def _progress(total):
    from tqdm import tqdm
    return tqdm(total=total, delay=1.0, unit="s", unit_scale=False, file=sys.stderr,
                bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated [{elapsed}<{remaining}]",
                leave=False)
