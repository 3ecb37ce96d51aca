"""Whom a solver failure blames: the block of a value that is not finite, else the
fastest-changing states."""
import numpy as np

from .overflow import bounded, first, what


def culprit(plan, t, x):
    """Which block to blame for a solver failure at (t, x): a not-finite signal just after t,
    else the fastest-changing states."""
    try:
        for s in (t, t + 1e-12 * max(1.0, abs(t))):     # the solver failed to step past t
            dx = plan.rhs(s, x)
            bad = np.flatnonzero(~np.isfinite(plan.S))
            if bad.size:
                name, port = max((k for k, start in plan.signal_offsets.items() if start <= bad[0]),
                                 key=plan.signal_offsets.get)
                return f" (signal '{name}.{port}' is not finite there: block '{name}')"
            if not bounded(dx):
                i = first(dx)
                return f" (the derivative of block '{plan.state_owner[i]}' {what(dx[i])} there)"
        dx = np.abs(plan.rhs(t, x))
        return f" (fastest-changing states in block '{plan.state_owner[int(np.argmax(dx))]}')"
    except Exception:
        return ""


def calm(culprit):
    """Whether a failure with this culprit (culprit's text) blew nothing up: then another
    solver may go on (cosim.retry); where a value is not finite or overflows, an implicit
    solver would only hide the blow-up (Radau ends x' = 1e10 x + 1 at -1e-10)."""
    return culprit.startswith(" (fastest-changing")
