"""(b) The baseline: the closed loop as one hand-written numpy right-hand side, scipy RK45.

State X = [plant x (12): qa, qad, qm, qmd | reference generator w (9) | PID integral of I e (3),
derivative filter (3)], 27 values (rad, rad/s). The block equations are those of
`loop_numpy` (plain Python and numpy, nothing compiled), M, C and G evaluated in plain
Python; `baseline_lambdify` runs the same loop with them lambdified to numpy.
"""
import numpy as np
from scipy.integrate import solve_ivp

from .loop_numpy import LoopBlocks

N_STATES = 27


class ClosedLoop:
    """rhs(t, X) -> dX/dt of the whole loop; counts its calls in nfev."""

    def __init__(self, exp, blocks=None):
        self.exp = exp
        self.blocks = blocks or LoopBlocks(exp)
        self.nfev = 0

    def x0(self):
        b = self.blocks
        return np.concatenate([b.x0(), b.w0(), b.c0()])

    def rhs(self, t, X):
        self.nfev += 1
        b = self.blocks
        x, w, c = X[0:12], X[12:21], X[21:27]
        qa_ref = self.exp.reference(t)
        qm_ref, _, _ = b.refgen_out(w, qa_ref)
        tau = b.controller_out(c, qm_ref, x[6:9], qa_ref)
        dX = np.empty(N_STATES)
        dX[0:12] = b.plant_der(x, tau)
        dX[12:21] = b.refgen_der(w, qa_ref)
        dX[21:27] = b.controller_der(c, qm_ref, x[6:9], qa_ref)
        return dX


def simulate(exp, method="RK45", rtol=None, atol=None, blocks=None):
    """Integrate the closed loop; returns (final arm angles qa (rad), rhs evaluations)."""
    loop = ClosedLoop(exp, blocks)
    sol = solve_ivp(loop.rhs, (0.0, exp.t_end), loop.x0(), method=method,
                    rtol=exp.rtol if rtol is None else rtol, atol=exp.atol if atol is None else atol)
    if not sol.success:
        raise RuntimeError(f"baseline {method} failed for {exp.name}: {sol.message}")
    return sol.y[0:3, -1].copy(), loop.nfev


def reference_solution(exp, rtol=1e-8, atol=1e-10):
    """Final arm angles (rad) of the tight-tolerance solution of the same equations (Radau)."""
    return simulate(exp, method="Radau", rtol=rtol, atol=atol)[0]
