"""Coupling schemes of the Co-Simulation master, one class each (as MasterSim separates
its algorithms): given a macro step [t, t + h] they run the master's passes and return
(state at t + h, FMU outputs at t + h, largest |output - guess|, converged).

Explicit: one pass, the FMU outputs extrapolated.  FixedPoint: passes repeated from the
rolled-back state, each starting from the last outputs (relaxed), until the outputs
agree with the guess.  Newton: the same fixed point solved by Newton's method on the
coupled outputs, from the outputs extrapolated quadratically (cosim.fmi.master.start: most
steps then converge in their first pass, accepted within FIRST of the tolerance), with a
finite-difference Jacobian of the pass (one pass per coupled output; kept while the step
size stays and the iteration converges quickly).
"""
import numpy as np

FIRST = 0.1     # Newton: the first pass (from an extrapolation, not an iterate) is accepted
                # within this fraction of the tolerance (where a second pass is allowed)


class Explicit:
    name = "explicit"

    def __init__(self, coupling):
        self.cp = coupling

    def solve(self, master, t, h, snap):
        pred = master.predict(t, h)
        x, z, _ = master.coupled_pass(t, h, snap, None)
        return x, z, _largest(z, pred, master.coupled), True

    def describe(self, master):
        text = (f"{self.name} {master.cp.sweep}, extrapolation {master.cp.extrapolation}")
        if master.cp.outputs == "nodes":
            text += ", feedthrough outputs at the nodes"
        return text + (", step control" if master.cp.step_control else "")


class FixedPoint(Explicit):
    name = "implicit fixed-point"

    def solve(self, master, t, h, snap):
        guess, u = master.predict(t, h), None
        for it in range(self.cp.max_iterations):
            if it:
                master.stats["rollbacks"] += 1
            x, z, u_next = master.coupled_pass(t, h, snap, guess, u)
            residual, scaled = master.residual(z, guess)
            if scaled <= 1.0:
                return x, z, residual, True
            guess = guess + self.cp.relaxation * (z - guess)
            u = u_next
        return x, z, residual, False

    def describe(self, master):
        return super().describe(master) + f", relaxation {self.cp.relaxation:g}"


class Newton(Explicit):
    name = "implicit newton"

    def __init__(self, coupling):
        super().__init__(coupling)
        self.J, self.h_J, self.A = None, None, None

    def solve(self, master, t, h, snap):
        guess = master.start(t, h)
        ck = master.checked
        for it in range(self.cp.max_iterations):
            if it:
                master.stats["rollbacks"] += 1
            x, z, _ = master.coupled_pass(t, h, snap, guess)
            residual, scaled = master.residual(z, guess)
            if scaled <= (FIRST if it == 0 and self.cp.max_iterations > 1 else 1.0):
                return x, z, residual, True
            if self.J is None or abs(h - self.h_J) > 0.25 * h or it >= 2:
                self.J, self.h_J = self.jacobian(master, t, h, snap, guess, z), h
                self.A = self.J - np.eye(self.J.shape[0])
            step = np.linalg.solve(self.A, (guess - z)[ck])
            new = z.copy()
            new[ck] = guess[ck] + step
            guess = new
        return x, z, residual, False

    def jacobian(self, master, t, h, snap, guess, z):
        """d(outputs at t + h)/d(guess) on the coupled outputs, by forward differences."""
        ck = np.flatnonzero(master.checked)
        J = np.empty((ck.size, ck.size))
        delta = max(1e-7, np.sqrt(master.rtol))
        for col, j in enumerate(ck):
            g = guess.copy()
            dj = delta * max(1.0, abs(g[j]))
            g[j] += dj
            master.stats["rollbacks"] += 1
            _, zj, _ = master.coupled_pass(t, h, snap, g)
            J[:, col] = (zj[ck] - z[ck]) / dj
        return J


def _largest(a, b, mask):
    return float(np.max(np.abs(a[mask] - b[mask]))) if mask.any() else 0.0


def scheme_for(coupling):
    """The scheme class of a Coupling."""
    if coupling.scheme == "explicit":
        return Explicit
    return Newton if coupling.iteration == "newton" else FixedPoint
