"""Another try where the solver failed (cosim.errors.SolverFailed: a failed step, no
progress) with nothing blown up (no value not finite or overflowing: an implicit solver
would only hide a blow-up).

auto's choice is made from the Jacobian at the start, which misses a problem that becomes
stiff later (the Robertson problem: slow at t = 0, stiff from 1e-3 s on). Its explicit
method looks at the modes again after 10, 100, 1000, ... steps of the run (an explicit
method on a problem turned stiff goes unstable within a few hundred):
once stiff (cosim.errors.BecameStiff), the interval is integrated again from its start with
auto's stiff solver (Run.stiff_method: CVODE or LSODA). A step size carried over an event
(first_step: the last step before it) can be too large for the solver's restart there,
and LSODA itself can fail where Radau does not (Robertson at its event at 2e7 s): a failed
interval is tried again from its start, without the carried step size, then, under auto, with the next stiffer method (NEXT),
which the run keeps. A retried interval records into a copy of the rows before it (the
failed try's rows stay with its error); when every try fails, the first failure is raised.
`result.info["solver_retries"]` lists every retry.
"""
import logging

from .errors import BecameStiff, SolverFailed

log = logging.getLogger("cosim")

EXPLICIT = ("RK45", "RK23", "DOP853")
NEXT = {"LSODA": "Radau", "BDF": "Radau", "CVODE": "Radau"}


def integrate_retrying(run, method, t0, x0, t_stop, z_prev, h_last, bar):
    """(run._integrate's (t, x, z, h, event), the method that ran) over t0 -> t_stop."""
    n, grid_pos, first = len(run.rows), run.grid_pos, None
    while True:
        try:
            return run._integrate(method, t0, x0, t_stop, z_prev, h_last, bar, True), method
        except SolverFailed as exc:
            first = first or exc
            if not exc.calm:
                raise first from None
            if isinstance(exc, BecameStiff):
                stiff = run.stiff_method()
                method, how = stiff, f"auto: {stiff} instead of {method} (stiff)"
                run.note_method(method)
            elif method in EXPLICIT:
                raise first from None
            elif h_last is not None and method != "CVODE":    # CVODE estimates its own
                h_last, how = None, "without the last step size"
            elif run.auto and method in NEXT:
                method, how = NEXT[method], f"auto: {NEXT[method]} instead of {method}"
                run.note_method(method)
            else:
                raise first from None
            run.rows, run.grid_pos = _first_rows(run.rows, n), grid_pos
            run.info.setdefault("solver_retries", []).append(
                {"t": t0, "solver": method, "how": how, "why": str(exc)})
            log.info("solver retried from t = %.6g s (%s): %s", t0, how, exc)


def _first_rows(rows, n):
    """A new recording of the first n rows of `rows` (a cosim.simulate.Recording)."""
    times, data = rows.arrays()
    kept = type(rows)(data.shape[1], max(n, 256))
    at, values = kept.space(n)
    at[:], values[:] = times[:n], data[:n]
    kept.commit(n)
    return kept
