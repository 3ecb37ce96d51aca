"""The Co-Simulation master: macro steps over the diagram's Co-Simulation FMUs.

Without a `coupling` setting a Co-Simulation FMU is a sampled block (sample and hold,
cosim.fmi.block).  With one, this master takes the FMUs out of the engine's sample hits
and steps the whole diagram macro step by macro step, [t, t + H]:

- a *pass* integrates the native part of the diagram over [t, t + H] (with its own
  sample hits and events) while each FMU's outputs follow a polynomial in time
  (extrapolated from past communication points, or interpolated towards a guess at
  t + H) and samples every FMU's inputs at t + H/4, H/2, 3H/4 and H, then steps each
  FMU with the mean of its inputs over the step (Boole's rule: the constant input with
  the impulse of the native signal), or where the FMU can interpolate inputs, with their
  best linear fit (value and first derivative, fmi2SetRealInputDerivatives);
  Gauss-Seidel: the FMUs step one after the other, each seeing the newest end values;
  Jacobi: every subsystem sees the previous pass's values; with outputs = "nodes" an FMU
  with direct feedthrough steps node to node (cosim.fmi.members) and the others see its
  outputs at the nodes (a broken line; in a repeated pass, the last pass's line with its
  end moved to the guess);
- a scheme (cosim.fmi.schemes) runs one pass (explicit) or repeats it until the FMU
  outputs at t + H agree with the guess the pass started from (implicit), rolling back
  the engine's continuous, discrete and recorded state and every FMU's state
  (fmi2GetFMUstate / fmi2SetFMUstate) before each repetition;
- with step control the difference between the extrapolated and the computed outputs
  is the error estimate: a step above the tolerance is rolled back and retried smaller,
  the next step resized, between min_step and max_step.

The native part between two nodes is integrated in compiled code where it can be
(cosim.fmi.driven: RK45, or ROS34PW2 / Rodas3 where the run's solver is one of them, as auto
makes it on a native part stiff between the communication points, its Jacobian kept across
the nodes and passes; no zero crossing, no step hook; result.info["between_nodes"] says
which method, result.info["native_intervals"] counts the intervals integrated there and those
left to scipy), and where every FMU is on the compiled path too, a whole pass is one compiled
call (cosim.fmi.passes; result.info["passes"]: compiled and Python passes), and at a fixed
step the macro-step loop too (cosim.fmi.macro; result.info["macro_loop"]: its steps).

result.info reports macro_steps, rejected_steps, coupling_iterations, rollbacks and
coupling_residual (the largest |output - guess| at an accepted step, in the outputs'
units).
"""
import logging
from dataclasses import replace

import numpy as np

from cosim.plan import DISC
from cosim.simulate import RODAS_FALLBACK, ROSENBROCK, Run

from . import coupling as cpl
from .driven import METHODS, Driven
from .macro import MacroLoop
from .members import NODES, Member
from .passes import CompiledPass
from .schemes import Explicit, scheme_for

log = logging.getLogger("cosim")
parse = cpl.parse


def members_of(plan):
    """The plan's entries that are Co-Simulation FMUs (cosim.fmi.block.FMU)."""
    return [e for e in plan.discrete
            if hasattr(e.block, "cs_capabilities") and e.block.kind == "cs"]


def wanted(plan, coupling):
    """True when the plan has Co-Simulation FMUs and a coupling is asked for (diagram or block)."""
    members = members_of(plan)
    return bool(members) and (coupling is not None or any(
        e.block.coupling or e.block.extrapolation for e in members))


class MasterRun(Run):
    """A Run whose Co-Simulation FMUs are stepped by the master (see the module doc)."""

    def __init__(self, plan, t_end, coupling, **options):
        super().__init__(plan, t_end, **options)
        coupling = coupling or cpl.Coupling()       # set on the blocks only
        notices = []
        entries = members_of(plan)
        self.members = [Member(e, coupling, notices) for e in entries]
        self.native = [e for e in plan.discrete if e not in entries]
        steps = sorted({m.block.h for m in self.members})
        self.h0 = steps[0]
        if len(steps) > 1:
            notices.append(f"one communication step for all FMUs: {self.h0:g} s (the smallest "
                           f"of their steps {', '.join(f'{s:g}' for s in steps)})")
        self.retry = all(m.restorable and m.variable_step for m in self.members)
        if coupling.step_control and not self.retry:
            notices.append("step control needs FMUs that get and set their state and accept "
                           "variable steps: fixed communication step")
            coupling = replace(coupling, step_control=False)
        iterating = any(m.iterates for m in self.members)
        if not coupling.order:
            coupling = replace(coupling, order="gauss-seidel" if iterating else "jacobi")
        if coupling.iteration == "newton" and coupling.order == "jacobi":
            notices.append("the Newton iteration runs its passes in Gauss-Seidel order")
            coupling = replace(coupling, order="gauss-seidel")
        self.cp = coupling
        self.min_step = coupling.min_step or self.h0 / 64
        self.max_step_c = coupling.max_step or self.h0 * 64
        self.tol = coupling.tolerance or self.rtol
        self.scheme = (scheme_for(replace(coupling, scheme="implicit")) if iterating
                       else Explicit)(coupling)
        for text in notices:
            log.warning("notice: %s", text)
        self.notices = notices
        # one flat vector z of all members' outputs; which elements feed some input
        sizes = [m.out.stop - m.out.start for m in self.members]
        offsets = np.cumsum([0] + sizes)
        for m, a, b in zip(self.members, offsets[:-1], offsets[1:]):
            m.z = slice(int(a), int(b))
        self.idx = np.concatenate([np.arange(m.out.start, m.out.stop) for m in self.members])
        read = set()
        for e in plan.entries:
            for v in e.in_views:
                read.update(np.arange(v.start, v.stop).tolist() if isinstance(v, slice)
                            else np.asarray(v).tolist())
        self.coupled = np.array([i in read for i in self.idx], dtype=bool)
        iterating = np.zeros(self.idx.size, dtype=bool)
        for m in self.members:
            iterating[m.z] = m.iterates
        self.checked = self.coupled & iterating       # the residual's elements
        self.any_checked = bool(self.checked.any())
        self.pieces = []        # (rows of S, t, h, outputs at the nodes): see add_pieces
        self.driven = Driven(self) if Driven.usable(self) else None
        self.compiled = CompiledPass(self) if CompiledPass.usable(self) else None
        self.macro = MacroLoop(self) if MacroLoop.usable(self) else None
        self.stats = {"macro_steps": 0, "rejected_steps": 0, "coupling_iterations": 0,
                      "rollbacks": 0, "coupling_residual": 0.0, "unconverged_steps": 0}

    # -- the signals driven by the FMUs -----------------------------------------------------
    def drive(self, t, S):
        dt = t - self.t0
        S[self.idx] = self.C[0] + dt * (self.C[1] + dt * (self.C[2] + dt * self.C[3]))
        for rows, t0, h, values in self.pieces:     # outputs known at the nodes: the broken line
            s = min(max((t - t0) / h, 0.0), 1.0) * (NODES.size - 1)
            k = min(int(s), NODES.size - 2)
            S[rows] = values[k] + (s - k) * (values[k + 1] - values[k])

    def set_drive(self, t, coefficients):
        self.t0, self.C = t, coefficients

    def hold(self, t, z):
        c = np.zeros((4, z.size))
        c[0] = z
        self.set_drive(t, c)
        self.pieces = []

    def add_pieces(self, m, t, h):
        """From now in this pass, member m's outputs between the nodes are the broken line
        through its outputs at the nodes (outputs = "nodes")."""
        if m.node_outputs is not None:
            self.pieces.append((self.idx[m.z], t, h, m.node_outputs))

    def outputs(self):
        return np.concatenate([m.block.cs_outputs() for m in self.members])

    def predict(self, t, h):
        """Each member's outputs at t + h extrapolated from its past communication points."""
        z = np.empty(self.idx.size)
        for m in self.members:
            c = m.coefficients(1, t)
            z[m.z] = c[0] + h * (c[1] + h * c[2])
        return z

    def start(self, t, h):
        """The Newton iteration's first guess: each member's outputs at t + h on the polynomial
        through its last three communication points (fewer at the start; the members share
        their times), whatever the extrapolation that shapes the outputs inside the step."""
        points = [m.history[-3:] for m in self.members]
        times = [p[0] for p in points[0]]
        t1, weights = t + h, []
        for tj in times:                        # Lagrange's form: a weight per point
            w = 1.0
            for ti in times:
                if ti != tj:
                    w *= (t1 - ti) / (tj - ti)
            weights.append(w)
        if len(points) == 1:
            return sum(w * p[1] for w, p in zip(weights, points[0]))
        return np.concatenate([sum(w * p[1] for w, p in zip(weights, pts)) for pts in points])

    def residual(self, a, b):
        """(max |a - b|, max |a - b| / (atol + tol |.|)) over the residual's elements (0, 0
        when there are none)."""
        if not self.any_checked:
            return 0.0, 0.0
        a, b = a[self.checked], b[self.checked]
        d = np.abs(a - b)
        return float(d.max()), float((d / (self.atol + self.tol * np.maximum(np.abs(a),
                                                                             np.abs(b)))).max())

    # -- engine state ----------------------------------------------------------------------
    def snapshot(self, t, x):
        p = self.plan
        return (t, x.copy(), p.d.copy(), p.S.copy(), dict(self.hit_count), len(self.rows),
                self.grid_pos, None if self.z_prev is None else self.z_prev.copy(), self.h_last,
                None if self.driven is None else self.driven.save())

    def restore(self, snap):
        t, x, d, S, hits, n, grid_pos, z_prev, h_last, work = snap
        if self.driven is not None:
            self.driven.load(work)
        self.plan.d[:] = d
        self.plan.S[:] = S
        self.hit_count = dict(hits)
        self.rows.truncate(n)
        self.grid_pos = grid_pos
        self.z_prev = None if z_prev is None else z_prev.copy()
        self.h_last = h_last
        return x.copy()

    def settle(self, t, x):
        """At the start: the outputs at t, then blocks that wait for their inputs leave
        initialization (leave_initialization, where a block has it), then FMUs with
        feedthrough read their outputs from their inputs at t, in order.  Returns x0."""
        plan, hits = self.plan, self.due(t)

        def outputs_only():
            self.hold(t, self.outputs())
            self.drive(t, plan.S)
            for e in plan.order:
                if e.kind != DISC or e.root in hits:
                    e.write(plan.S, e.block.output(t, x[e.xs], plan.d[e.ds], e.inputs(plan.S)))

        outputs_only()
        for e in plan.entries:
            if hasattr(e.block, "leave_initialization"):
                e.block.leave_initialization(t, e.inputs(plan.S))
        x = plan.initial_state()
        for m in self.members:
            if m.feedthrough:
                outputs_only()
                m.block.cs_read(m.inputs(plan.S))
        self.hold(t, self.outputs())
        return x

    def next_hit(self, e):
        return self.t_start + e.offset + self.hit_count[e] * e.period

    def due(self, t):
        return [e for e in self.native if self.next_hit(e) <= t + 1e-12 * max(1.0, t)]

    def major(self, t, x, first=False):
        """Outputs and updates of the native part at a major time t (FMU outputs as driven)."""
        self.drive(t, self.plan.S)
        hits = self.due(t)
        self.plan.major_step(t, x, hits, first=first)
        for e in hits:
            self.hit_count[e] += 1
        self.record_point(t)
        if self.plan.n_zero_crossings:
            self.z_prev = self.plan.zero_crossings(t, x)

    def advance_sampled(self, t, x, t1):
        """advance() to t1 through the sampling nodes; self.nodes: (t-, x, S) at each."""
        self.nodes = []
        for s in NODES[1:]:
            ts = t1 if s == 1.0 else t + s * (t1 - t)
            x = self.advance(t if not self.nodes else self.nodes[-1][0], x, ts)
            t_left = float(np.nextafter(ts, -np.inf))
            self.plan.continuous_outputs(t_left, x)
            self.nodes.append((ts, t_left, x.copy(), self.plan.S.copy()))
        return x

    def sampled_inputs(self, t, ends):
        """Each member's inputs at the nodes, the FMU outputs going towards `ends`."""
        S = self.plan.S
        end_state = S.copy()
        self.set_drive(t, np.hstack([m.coefficients(1, t, ends[m.z], self.nodes[-1][0])
                                     for m in self.members]))
        out = [[m.history[-1][2]] for m in self.members]
        for _, t_left, x, S_node in self.nodes:
            S[:] = S_node
            self.plan.continuous_outputs(t_left, x)
            for k, m in enumerate(self.members):
                out[k].append(m.inputs(S))
        S[:] = end_state
        return out

    def advance(self, t, x, t1):
        """Integrate the native part from t to t1 (its hits and events inside); state at t1-."""
        plan = self.plan
        while t < t1 - 1e-12 * max(1.0, t1):
            t_stop = t1
            for e in self.native:
                t_stop = min(t_stop, self.next_hit(e))
            for e in self.time_events:
                t_stop = min(t_stop, e.block.next_time_event(t))
            if t_stop <= t + 1e-12 * max(1.0, t):      # a hit at a sampling node
                self.major(t, x)
                continue
            if plan.n_states == 0:
                t, event = t_stop, False
            else:
                t, x, self.z_prev, self.h_last, event = self._integrate(
                    self.method, t, x, t_stop, self.z_prev, self.h_last, None)
            if not event and t < t1 - 1e-12 * max(1.0, t1):
                self.record_grid(t, lambda s: x, inclusive=False)
                self.major(t, x)
        return x

    def _integrate(self, method, t0, x0, t_stop, z_prev, h_last, bar, stiff_check=False):
        """cosim.simulate's, in compiled code where the interval allows (cosim.fmi.driven);
        an interval of a Rosenbrock method left to scipy: Radau's."""
        d = self.driven
        if d is not None:
            out = (d.integrate(t0, x0, t_stop, h_last) if method == d.method
                   and (h_last or method != "RK45") and t_stop > t0 and bar is None
                   and not stiff_check else None)
            if out is not None:
                return out[0], out[1], z_prev, out[2], False
            d.counts["scipy"] += 1
            d.forget()
        if method in ROSENBROCK:
            method = RODAS_FALLBACK
        return super()._integrate(method, t0, x0, t_stop, z_prev, h_last, bar, stiff_check)

    def rosenbrock_between(self):
        """True where the native part between the nodes can take ROSENBROCK's methods
        (cosim.fmi.driven)."""
        return self.driven is not None and Driven.takes_rosenbrock(self)

    def whole_segments(self, method):
        return False        # the recorded rows must see the driven FMU outputs

    def _left_limited(self, t_stop, structure=None):
        t_left, rhs, jac = super()._left_limited(t_stop, structure)
        drive, S = self.drive, self.plan.S

        def driven_rhs(t, x):
            drive(t if t < t_left else t_left, S)
            return rhs(t, x)

        def driven_jac(t, x):
            drive(t if t < t_left else t_left, S)
            return jac(t, x)
        return t_left, driven_rhs, (driven_jac if jac is not None else None)

    # -- one pass ---------------------------------------------------------------------------
    def coupled_pass(self, t, h, snap, guess, u_guess=None):
        """Native part over [t, t + h] seeing the FMU outputs go towards `guess` (None:
        extrapolated), then every FMU stepped.  Returns (x at t + h, outputs z at t + h,
        the input samples for the next Jacobi pass)."""
        self.stats["coupling_iterations"] += 1
        x = self.restore(snap)
        t1 = t + h
        pred = self.predict(t, h) if guess is None else None
        self.pieces = []
        if self.compiled is not None:
            out = self.compiled.run_pass(t, h, x, guess, pred)
            if out is not None:
                return out[0], out[1], None
            x = self.restore(snap)
        self.set_drive(t, np.hstack([m.coefficients(1, t, None if guess is None else guess[m.z],
                                                    t1) for m in self.members]))
        for m in self.members:
            if m.done is not None:
                self.add_pieces(m, t, h)
            elif m.node_outputs is not None and guess is not None:   # the last pass's shape,
                ends = guess[m.z] - m.node_outputs[-1]               # its end moved to the guess
                self.pieces.append((self.idx[m.z], t, h, m.node_outputs + NODES[:, None] * ends))
        x = self.advance_sampled(t, x, t1)
        jacobi = self.cp.sweep == "jacobi"
        current = (pred if guess is None else guess).copy()
        z = current.copy()
        for k, m in enumerate(self.members):
            if m.done is not None:              # an explicit member: stepped once per step
                z[m.z] = m.done
            else:
                if jacobi:
                    samples = None if u_guess is None else u_guess[k]
                else:
                    samples = self.sampled_inputs(t, current)[k]
                z[m.z] = m.step(t, h, samples)
                if not jacobi:
                    self.add_pieces(m, t, h)
                if not m.iterates:
                    m.done = z[m.z].copy()
            if not jacobi:
                current[m.z] = z[m.z]
        if jacobi:
            for m in self.members:
                if m.done is None:
                    self.add_pieces(m, t, h)
        u_next = self.sampled_inputs(t, z) if jacobi else None   # from these outputs
        return x, z, u_next

    # -- the loop ---------------------------------------------------------------------------
    def _loop(self):
        plan = self.plan
        t, x = self.t_start, plan.initial_state()
        self.hit_count = {e: 0 for e in self.native}
        self.z_prev, self.h_last = None, None
        self.hold(t, self.outputs())
        plan.drive = self.drive
        try:
            x = self.settle(t, x)
            self.major(t, x, first=True)
            for m in self.members:
                m.remember(t, m.block.cs_outputs(), m.inputs(plan.S))
            self.method = self._choose_method(x)
            if self.driven is not None and self.method in ROSENBROCK:
                self.driven.use(self.method)
            compiled = self.driven is not None and self.method in METHODS
            self.info["between_nodes"] = ("compiled " if compiled else "") + self.method
            if plan.n_zero_crossings:
                self.z_prev = plan.zero_crossings(t, x)
            h = self.h0
            end = self.t_end
            while t < end - 1e-12 * max(1.0, end):
                if self.macro is not None:      # compiled macro steps, where they can run
                    t, x, h = self.macro.run(t, x, h)
                    if t >= end - 1e-12 * max(1.0, end):
                        break
                h = min(h, end - t)
                if end - t - h < 1e-3 * h:
                    h = end - t
                t, x, h = self.macro_step(t, x, h)
        finally:
            plan.drive = None
            for m in self.members:
                m.release()
            self.info.update(self.stats)
            if self.stats["unconverged_steps"]:
                log.warning("the coupling did not converge in %d of %d macro steps (largest "
                            "residual %.3g)", self.stats["unconverged_steps"],
                            self.stats["macro_steps"], self.stats["coupling_residual"])
            self.info["coupling"] = self.scheme.describe(self)
            if self.driven is not None:
                self.info["native_intervals"] = dict(self.driven.counts)
            compiled = self.compiled.ran if self.compiled is not None else 0
            self.info["passes"] = {"compiled": compiled,
                                   "python": self.stats["coupling_iterations"] - compiled}
            compiled = self.macro.ran if self.macro is not None else 0
            self.info["macro_loop"] = {"compiled": compiled,
                                       "python": self.stats["macro_steps"] - compiled}
        self.record_grid(end, lambda s: x, inclusive=True)

    def macro_step(self, t, x, h):
        """One accepted macro step from t (rolled back and retried while rejected)."""
        snap = self.snapshot(t, x)
        step_control = self.cp.step_control
        while True:
            for m in self.members:
                m.save()
            x_end, z, residual, converged = self.scheme.solve(self, t, h, snap)
            if not converged and self.retry and h / 2 >= self.min_step:
                self.reject(snap)
                h /= 2
                continue
            if not converged:
                self.stats["unconverged_steps"] += 1
            factor = 2.0
            if step_control:
                err, order = self.error(t, h, z)
                factor = min(2.0, max(0.2, 0.9 * err ** (-1.0 / order))) if err > 0 else 2.0
                if err > 1 and h > self.min_step * (1 + 1e-9):
                    self.reject(snap)
                    h = max(self.min_step, h * factor)
                    continue
            break
        for m in self.members:
            m.release()
        self.stats["macro_steps"] += 1
        self.stats["coupling_residual"] = max(self.stats["coupling_residual"], residual)
        t1 = t + h
        if self.plan.n_states == 0:     # no integration recorded the grid inside the step
            self.set_drive(t, np.hstack([m.coefficients(1, t, z[m.z], t1) for m in self.members]))
            self.record_grid(t1, lambda s: x_end, inclusive=False)
        self.hold(t1, z)
        self.major(t1, x_end)
        for m in self.members:
            m.remember(t1, z[m.z], m.inputs(self.plan.S))
        if step_control:
            h = min(self.max_step_c, max(self.min_step, h * factor))
        else:
            h = min(self.h0, 2 * h)         # back to the communication step after a halving
        return t1, x_end, h

    def reject(self, snap):
        self.stats["rejected_steps"] += 1
        self.stats["rollbacks"] += 1
        for m in self.members:
            if m.dirty:
                m.block.set_fmu_state(m.saved)
            m.release()
        self.restore(snap)

    def error(self, t, h, z):
        """(error estimate, its order): the extrapolated against the computed outputs."""
        pred = self.predict(t, h)
        order = 1 + min(min(m.degree, len(m.history) - 1) for m in self.members)
        mask = self.coupled
        if not mask.any():
            return 0.0, order
        a, b = z[mask], pred[mask]
        return float(np.max(np.abs(a - b) / (self.atol + self.rtol * np.abs(a)))), order
