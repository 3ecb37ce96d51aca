"""Zero crossings: which changed sign, where in a step the first did, and those that follow
an event at once.

An event may leave an indicator just short of zero, crossing it at once after (an FMU's
indicator that is -1e-16 when the event that arms it is done).  Such a crossing belongs to
the same instant: it is handled before the row of that time is recorded, as fmpy handles
it (CVODE's root finding right after the restart), not one step later.
"""
import numpy as np
from scipy import optimize

CHAIN = 10          # events that follow each other at one instant, at most
AHEAD = 1e-12       # how far the look goes (times max(1, |t|) s)


def crossed(z_old, z_new):
    """Which zero crossings changed sign from z_old to z_new (to or through zero)."""
    return ((z_old < 0) & (z_new >= 0)) | ((z_old > 0) & (z_new <= 0))


def locate(plan, dense, t_old, t_new, z_old, which, indicators=None):
    """Earliest crossing time in (t_old, t_new] of the crossings `which` (indices; dense:
    the states over the step) and which crossings fire there. indicators: a function of
    s giving the zero crossings at (s, dense(s)) (compiled; default the plan's)."""
    if indicators is None:
        def indicators(s):
            return plan.zero_crossings(s, dense(s))
    times = {}
    for i in which:
        def g(s, i=i):
            return indicators(s)[i]
        try:
            times[i] = optimize.brentq(g, t_old, t_new, xtol=1e-12 + 1e-12 * abs(t_new))
        except ValueError:
            times[i] = t_new
    t_ev = min(times.values())
    fired = np.zeros(plan.n_zero_crossings, dtype=bool)
    for i, ti in times.items():
        if ti <= t_ev + 1e-10 * max(1.0, abs(t_ev)):
            fired[i] = True
    # step just past the crossing so the new sign is seen by the handler
    t_after = min(t_new, t_ev + 1e-12 * max(1.0, abs(t_ev)))
    return t_after, fired


def after_event(plan, t, x):
    """(t, x, z) once no zero crossing changes sign within AHEAD max(1, |t|) s after t (the
    states moved along their derivatives); each that does fires there, at most CHAIN times.
    The plan's signals are left at (t, x)."""
    z = plan.zero_crossings(t, x)
    for _ in range(CHAIN):
        dt = AHEAD * max(1.0, abs(t))
        x_next = x + dt * plan.rhs(t, x) if plan.n_states else x
        fired = crossed(z, plan.zero_crossings(t + dt, x_next))
        if not fired.any():
            break
        t, x = t + dt, plan.events(t + dt, x_next, fired)
        plan.major_step(t, x, [])
        z = plan.zero_crossings(t, x)
    return t, x, plan.zero_crossings(t, x)
