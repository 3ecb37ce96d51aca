"""Helpers for block-level unit tests: run one block alone, check its declarations.

`run_block(block, t, inputs)` drives one block with given input signals and
returns its outputs and states on the times t, independently of the diagram
engine: continuous states are integrated with scipy (DOP853, tight tolerances,
stops at the block's time events and at given input breaks, zero crossings
located on the dense output and handed to `on_event`), sampled
blocks are stepped at their hits with Simulink's semantics (outputs from
(d, u), then `update`; outputs held in between, zero before the first hit).

`check_declarations(block)` probes `output()` with random inputs and reports
outputs whose direct-feedthrough declaration disagrees with what they do, and
outputs, derivatives or discrete updates of the wrong size.
"""
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, optimize

from .block import Constant, Continuous, Discrete
from .errors import DiagramError, SimulationError

_EPS = 1e-12


@dataclass
class BlockRun:
    """What `run_block` returns: time (s), outputs by port name, states over time."""
    time: np.ndarray
    outputs: dict                 # port name -> (len(time), size) array
    states: np.ndarray            # (len(time), n_states) continuous states
    discrete: np.ndarray          # (len(time), n_discrete) discrete states after each time
    events: list = field(default_factory=list)   # times (s) of zero-crossing events handled

    def __getitem__(self, port):
        """Output `port` over time: (n,) for a 1-element port, else (n, size)."""
        values = self.outputs[port]
        return values[:, 0] if values.shape[1] == 1 else values


def run_block(block, t, inputs=(), x0=None, breaks=(), rtol=1e-9, atol=1e-12, max_step=np.inf):
    """Run `block` alone on the increasing times `t` (s) against the given input signals.

    inputs: a dict port name -> signal, a sequence of signals in declared input order, or
    one signal for a single-input block. A signal is a callable of t (s) returning the
    port's values, or an array sampled on `t` ((len(t),) or (len(t), size)), linearly
    interpolated in between. x0 overrides the block's initial continuous states. breaks:
    times (s) where a callable signal jumps; integration stops there, as at the block's
    own time events, and sees the values from the left up to them.
    """
    t = np.asarray(t, dtype=float).ravel()
    if t.size == 0 or np.any(np.diff(t) <= 0):
        raise DiagramError(f"run_block({block.name}): t must be non-empty and strictly increasing")
    signals = _signals(block, t, inputs)

    def u_at(s):
        return tuple(f(s) for f in signals)

    x = (block.x0 if x0 is None else np.asarray(x0, dtype=float)).astype(float).copy()
    if x.size != block.n_states:
        raise DiagramError(f"run_block({block.name}): x0 has {x.size} values, the block "
                           f"has {block.n_states} states")
    state = _State(block, x, block.d0.astype(float).copy(), u_at, t, (rtol, atol, max_step),
                   np.sort(np.asarray(breaks, dtype=float).ravel()))
    block.initialize(float(t[0]))
    try:
        state.go()
    finally:
        block.finalize()
    sizes = [p.size for p in block.outputs]
    outputs = {p.name: np.array([row[k] for row in state.y_rows]).reshape(t.size, sizes[k])
               for k, p in enumerate(block.outputs)}
    return BlockRun(t, outputs, np.array(state.x_rows).reshape(t.size, block.n_states),
                    np.array(state.d_rows).reshape(t.size, block.d0.size), state.events)


class _State:
    """The time loop of run_block."""

    def __init__(self, block, x, d, u_at, t, tolerances, breaks):
        self.block, self.x, self.d, self.u_at, self.t = block, x, d, u_at, t
        self.breaks = breaks
        self.rtol, self.atol, self.max_step = tolerances
        st = block.sample_time
        self.sampled = isinstance(st, Discrete)
        self.constant = isinstance(st, Constant)
        if not (self.sampled or self.constant or isinstance(st, Continuous)):
            raise DiagramError(f"run_block({block.name}): unknown sample time {st!r}")
        self.held = tuple(np.zeros(p.size) for p in block.outputs)
        self.k_hit = 0
        if self.sampled:
            self.k_hit = max(0, int(np.ceil((t[0] - st.offset) / st.period - 1e-9)))
        self.y_rows, self.x_rows, self.d_rows, self.events = [], [], [], []
        self.i = 0             # next index of t to record

    def next_hit(self):
        st = self.block.sample_time
        return st.offset + self.k_hit * st.period if self.sampled else np.inf

    def outputs(self, s, x):
        if self.sampled or self.constant:
            return self.held
        return tuple(np.asarray(v, dtype=float).ravel()
                     for v in self.block.output(s, x, self.d, self.u_at(s)))

    def record_until(self, s_to, x_of, inclusive):
        t = self.t
        while self.i < t.size and (t[self.i] < s_to - _EPS or (inclusive and t[self.i] <= s_to + _EPS)):
            s = t[self.i]
            x = x_of(s)
            self.y_rows.append(self.outputs(s, x))
            self.x_rows.append(np.array(x, dtype=float))
            self.d_rows.append(self.d.copy())
            self.i += 1

    def major(self, s):
        """Sample hit processing at time s (outputs from (d, u), then the update)."""
        block = self.block
        if self.sampled and self.next_hit() <= s + _EPS * max(1.0, abs(s)):
            u = self.u_at(s)
            self.held = tuple(np.asarray(v, dtype=float).ravel().copy()
                              for v in block.output(s, self.x, self.d, u))
            self.d = np.asarray(block.update(s, self.x, self.d.copy(), u), dtype=float).ravel()
            self.k_hit += 1

    def go(self):
        block, t = self.block, self.t
        s, t_end = float(t[0]), float(t[-1])
        if self.constant:
            self.held = tuple(np.asarray(v, dtype=float).ravel().copy()
                              for v in block.output(s, self.x, self.d, self.u_at(s)))
        self.major(s)
        self.record_until(s, lambda _: self.x, inclusive=True)
        while s < t_end - _EPS * max(1.0, t_end):
            later = self.breaks[self.breaks > s + _EPS * max(1.0, abs(s))]
            t_stop = min(t_end, self.next_hit(), block.next_time_event(s),
                         later[0] if later.size else np.inf)
            if block.n_states:
                s, event = self.integrate(s, t_stop)
            else:
                s, event = t_stop, False
            if not event:
                self.record_until(s, lambda _: self.x, inclusive=False)
                self.major(s)
                self.record_until(s, lambda _: self.x, inclusive=True)

    def integrate(self, s0, t_stop):
        """Integrate the states from s0 to t_stop, or to the first zero crossing before."""
        block = self.block
        t_left = float(np.nextafter(t_stop, -np.inf))     # values from the left of t_stop

        def f(s, x):
            s = min(s, t_left)
            return np.asarray(block.derivative(s, x, self.d, self.u_at(s)), dtype=float)

        def z(s, x):
            s = min(s, t_left)
            return np.asarray(block.zero_crossings(s, x, self.d, self.u_at(s)), dtype=float)

        crossing = block.n_zero_crossings > 0
        solver = integrate.DOP853(f, s0, self.x, t_stop, rtol=self.rtol, atol=self.atol,
                                  max_step=self.max_step)
        z_old = z(s0, self.x) if crossing else None
        while solver.status == "running":
            s_old = solver.t
            message = solver.step()
            if solver.status == "failed":
                raise SimulationError(f"run_block({block.name}): solver failed at "
                                      f"t = {solver.t:.6g} s: {message}")
            dense = solver.dense_output()
            if crossing:
                z_new = z(solver.t, solver.y)
                crossed = np.flatnonzero(((z_old < 0) & (z_new >= 0)) | ((z_old > 0) & (z_new <= 0)))
                if crossed.size:
                    s_ev = min(_root(lambda s, k=k: z(s, dense(s))[k], s_old, solver.t)
                               for k in crossed)
                    self.record_until(s_ev, dense, inclusive=False)
                    s_ev = min(solver.t, s_ev + _EPS * max(1.0, abs(s_ev)))
                    self.x, self.d = (np.asarray(v, dtype=float).ravel() for v in
                                      block.on_event(s_ev, dense(s_ev), self.d.copy(),
                                                     self.u_at(s_ev)))
                    self.events.append(s_ev)
                    return s_ev, True
                z_old = z_new
            self.record_until(solver.t, dense, inclusive=False)
        self.x = solver.y.copy()
        return solver.t, False


def _root(g, a, b):
    try:
        return optimize.brentq(g, a, b, xtol=1e-13 + 1e-13 * abs(b))
    except ValueError:
        return b


def _signals(block, t, inputs):
    """One callable s -> 1-D array of the port's size per declared input."""
    ports = block.inputs
    if isinstance(inputs, dict):
        unknown = sorted(set(inputs) - {p.name for p in ports})
        if unknown:
            raise DiagramError(f"run_block({block.name}): no input '{unknown[0]}' "
                               f"(inputs: {', '.join(p.name for p in ports) or 'none'})")
        missing = [p.name for p in ports if p.name not in inputs]
        if missing:
            raise DiagramError(f"run_block({block.name}): no signal for input '{missing[0]}'")
        given = [inputs[p.name] for p in ports]
    else:
        given = [inputs] if (callable(inputs) or isinstance(inputs, np.ndarray)) else list(inputs)
        if len(given) != len(ports):
            raise DiagramError(f"run_block({block.name}): {len(given)} signal(s) for "
                               f"{len(ports)} input(s)")
    return [_signal(block, port, sig, t) for port, sig in zip(ports, given)]


def _signal(block, port, sig, t):
    where = f"run_block({block.name}), input '{port.name}'"
    if callable(sig):
        def f(s):
            value = np.asarray(sig(s), dtype=float).ravel()
            if value.size == 1 and port.size > 1:
                value = np.full(port.size, value[0])
            if value.size != port.size:
                raise DiagramError(f"{where}: the signal gave {value.size} values for "
                                   f"{port.size} elements")
            return value
        return f
    table = np.asarray(sig, dtype=float)
    table = table.reshape(t.size, -1) if table.size == t.size * port.size else None
    if table is None:
        raise DiagramError(f"{where}: an array signal must have len(t) x {port.size} values")
    columns = table.T.copy()

    def g(s):
        return np.array([np.interp(s, t, c) for c in columns])
    return g


# -- declarations ------------------------------------------------------------------------

@dataclass
class DeclarationReport:
    """Findings of `check_declarations`: errors (wrong declarations) and warnings."""
    block: str
    errors: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def ok(self):
        return not self.errors

    def __str__(self):
        lines = [f"error: {m}" for m in self.errors] + [f"warning: {m}" for m in self.warnings]
        return "\n".join(lines) or f"block '{self.block}': declarations agree with behaviour"


def check_declarations(block, t=0.0, x=None, d=None, trials=8, seed=0):
    """Probe a block's output() and report declarations that disagree with its behaviour.

    Errors: an output declared without direct feedthrough from an input that changes when
    only that input changes; output(), derivative() or update() giving the wrong number of
    values. Warning: an output declared with feedthrough from an input that never changed
    with it over `trials` random inputs. Probed at time t (s), states x (default x0) and d
    (default d0).
    """
    rng = np.random.default_rng(seed)
    report = DeclarationReport(block.name)
    x = (block.x0 if x is None else np.asarray(x, dtype=float)).astype(float)
    d = (block.d0 if d is None else np.asarray(d, dtype=float)).astype(float)
    name = f"block '{block.name}' ({block.type_name()})"

    def outputs(u):
        y = block.output(t, x.copy(), d.copy(), u)
        y = tuple(np.asarray(v, dtype=float).ravel() for v in y)
        return y

    def random_u():
        return tuple(rng.normal(size=p.size) for p in block.inputs)

    u = random_u()
    y = outputs(u)
    if len(y) != len(block.outputs):
        report.errors.append(f"{name}: output() gave {len(y)} value(s) for "
                             f"{len(block.outputs)} declared output(s)")
        return report
    for port, value in zip(block.outputs, y):
        if value.size != port.size:
            report.errors.append(f"{name}: output '{port.name}' is declared with {port.size} "
                                 f"element(s) but output() gave {value.size}")
    if block.n_states:
        dx = np.asarray(block.derivative(t, x.copy(), d.copy(), u)).ravel()
        if dx.size != block.n_states:
            report.errors.append(f"{name}: derivative() gave {dx.size} value(s) for "
                                 f"{block.n_states} states")
    if isinstance(block.sample_time, Discrete):
        nd = np.asarray(block.update(t, x.copy(), d.copy(), u)).ravel()
        if nd.size != d.size:
            report.errors.append(f"{name}: update() gave {nd.size} value(s) for {d.size} "
                                 f"discrete states")
    if report.errors:
        return report
    depends = {(o.name, i.name): False for o in block.outputs for i in block.inputs}
    for _ in range(trials):
        u = random_u()
        y = outputs(u)
        for j, port_in in enumerate(block.inputs):
            u2 = list(u)
            u2[j] = rng.normal(size=port_in.size)
            y2 = outputs(tuple(u2))
            for port_out, a, b in zip(block.outputs, y, y2):
                if not np.allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=True):
                    depends[(port_out.name, port_in.name)] = True
    for port_out in block.outputs:
        for port_in in block.inputs:
            declared = port_in.name in port_out.feedthrough
            seen = depends[(port_out.name, port_in.name)]
            if seen and not declared:
                report.errors.append(f"{name}: output '{port_out.name}' is declared without "
                                     f"direct feedthrough from input '{port_in.name}' but "
                                     f"changes when only '{port_in.name}' changes")
            elif declared and not seen:
                report.warnings.append(f"{name}: output '{port_out.name}' is declared with "
                                       f"direct feedthrough from input '{port_in.name}' but "
                                       f"never changed with it in {trials} trials")
    return report
