"""One Co-Simulation FMU under the master (cosim.fmi.master): its signals, the history of
its communication points, its saved state, and its step over [t, t + h].

The master samples every FMU's inputs at the nodes t + NODES h.  An FMU steps either once
(doStep(t, h) with the inputs' mean over the step, Boole's rule, or where it interpolates
inputs their best linear fit) or, with `outputs = "nodes"` for an FMU whose outputs depend
directly on its inputs, node to node (four doSteps of h/4, each input a ramp between its
samples at the ends of the sub-step), so that its outputs are known at every node: a fast
or saturating feedthrough (a controller's torque) reaches the other FMUs as it is inside
the step, not as a line between the step's ends.
"""
import numpy as np

from . import coupling as cpl

NODES = np.array([0.0, 0.25, 0.5, 0.75, 1.0])     # where the inputs are sampled, per step
WEIGHTS = np.array([7.0, 32.0, 12.0, 32.0, 7.0]) / 90.0          # Boole's rule: the mean
MOMENTS = WEIGHTS * (NODES - 0.5)                  # the mean of u (s/h - 1/2)


def _poly(times, values, t0):
    """(4, m) coefficients in powers of (t - t0) of the polynomial through the (1 to 3) points
    (Newton's divided differences)."""
    c = np.zeros((4, values[0].size))
    c[0] = values[0]
    if len(times) > 1:
        a, b = times[0] - t0, times[1] - t0
        fab = (values[1] - values[0]) / (b - a)
        c[0] -= fab * a
        c[1] = fab
        if len(times) > 2:
            fbc = (values[2] - values[1]) / (times[2] - times[1])
            fabc = (fbc - fab) / (times[2] - times[0])
            c[0] += fabc * a * b
            c[1] -= fabc * (a + b)
            c[2] = fabc
    return c


class Member:
    """One Co-Simulation FMU under the master: its signals, history and saved state."""

    def __init__(self, entry, coupling, notices):
        b = self.block = entry.block
        self.entry, self.name = entry, entry.name
        caps = b.cs_capabilities()
        self.restorable, self.interpolate = caps["state"], caps["interpolate"]
        self.variable_step = caps["variable_step"]
        self.feedthrough = b.cs_feedthrough()
        self.degree = cpl.EXTRAPOLATIONS[b.extrapolation or coupling.extrapolation]
        scheme = b.coupling or coupling.scheme
        if scheme == "implicit" and not self.restorable:
            notices.append(f"block '{self.name}': the FMU cannot get and set its state "
                           f"(canGetAndSetFMUstate): coupled explicitly")
            scheme = "explicit"
        self.iterates = scheme == "implicit"
        self.at_nodes = coupling.outputs == "nodes" and self.feedthrough
        s = entry.out_slices
        self.out = slice(s[0].start, s[-1].stop) if s else slice(0, 0)
        self.history = []            # (t, y, u) at the last communication points
        self.saved = None
        self.dirty = False           # stepped since its state was saved
        self.done = None             # an explicit member's outputs, once stepped in a macro step
        self.node_outputs = None     # (5, m) outputs at the nodes of this pass (outputs = "nodes")

    def inputs(self, S):
        views = self.entry.in_views
        return np.concatenate([S[v] for v in views]) if views else np.zeros(0)

    def remember(self, t, y, u):
        self.history = (self.history + [(t, y.copy(), u.copy())])[-3:]

    def coefficients(self, which, t, end=None, t_end=None):
        """Polynomial of outputs (which=1) or inputs (2) over the step: through the past
        points (as many as the degree wants), and through (t_end, end) when given."""
        if end is None:
            pts = self.history[-(self.degree + 1):]
        else:
            pts = self.history[-max(self.degree, 1):] + [(t_end, None, None)]
        times = [p[0] for p in pts]
        values = [p[which] for p in pts]
        if end is not None:
            values[-1] = end
        return _poly(times, values, t)

    def save(self):
        if self.restorable:
            self.saved = self.block.get_fmu_state()
        self.dirty, self.done, self.node_outputs = False, None, None

    def release(self):
        if self.saved is not None:
            self.block.free_fmu_state(self.saved)
        self.saved, self.dirty, self.done, self.node_outputs = None, False, None, None

    def step(self, t, h, samples):
        """doStep(t, h) from the saved state; outputs at t + h.  samples: the inputs at the
        nodes t + NODES h (the first from the history), or None: extrapolated.  The FMU gets
        their mean over the step (Boole's rule), or, where it interpolates inputs, their
        best linear fit (the mean and the first moment kept); with at_nodes it steps node
        to node (see the module doc) and node_outputs holds its outputs at the nodes."""
        if self.dirty:
            self.block.set_fmu_state(self.saved)
        if samples is None:
            c = self.coefficients(2, t)
            samples = [c[0] + (s * h) * (c[1] + (s * h) * (c[2] + (s * h) * c[3])) for s in NODES]
        samples = np.asarray(samples)
        self.dirty = True
        if self.at_nodes:
            return self._step_nodes(t, h, samples)
        mean = WEIGHTS @ samples
        if self.interpolate:
            slope = 12.0 * (MOMENTS @ samples) / h
            y = self.block.do_step(t, h, mean - slope * h / 2, slope)
        else:
            y = self.block.do_step(t, h, mean)
        if self.feedthrough:        # outputs at t + h from the inputs at t + h
            y = self.block.cs_read(samples[-1])
        return y.copy()

    def _step_nodes(self, t, h, samples):
        """Four doSteps between the nodes, the inputs a ramp between their samples (or their
        mean, where the FMU does not interpolate); the outputs read at each node."""
        ys = [self.history[-1][1]]
        for k in range(1, NODES.size):
            t0, hk = t + NODES[k - 1] * h, (NODES[k] - NODES[k - 1]) * h
            a, b = samples[k - 1], samples[k]
            if self.interpolate:
                self.block.do_step(t0, hk, a, (b - a) / hk)
            else:
                self.block.do_step(t0, hk, 0.5 * (a + b))
            ys.append(self.block.cs_read(b).copy())
        self.node_outputs = np.array(ys)
        return ys[-1].copy()
