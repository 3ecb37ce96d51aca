"""(l) The hand-compiled limit: the whole closed loop as one hand-written numba function, its
analytic Jacobian, and LSODA (scipy's odeint), for exactly the engine's experiments.

State X = [plant x (12) | reference generator w (9) | PID integral (3), filter (3)], 27 values,
as `baseline_numpy`. The reference is the engine's: the step, or the planner's clamped cubic
spline through its samples (as the TrajectoryPlanner block interpolates them), and the run is
split where the engine splits it (the start and the end of the move), on the same output grid.
M, C, G and their partials are the generated model functions (blocks/robot/dynamics*.py).
"""
import numpy as np
from numba import njit
from scipy.integrate import odeint

from cosim_blocks.robot import dynamics as dy
from cosim_blocks.sources import spline_params

from .experiments import StepReference

N_STATES = 27
GRID_S = 0.005          # the diagrams' output interval


@njit(cache=True)
def _reference(t, ref, out):
    """ref = [0, t_step, initial(3), final(3)] (a step) or [1, spline_params...] (a spline)."""
    if ref[0] == 0.0:
        base = 2 if t < ref[1] else 5
        for i in range(3):
            out[i] = ref[base + i]
        return
    p = ref[1:]
    m = int(p[0])
    times = p[1:1 + m]
    base = 1 + m
    if t >= times[m - 1]:
        last = base + (m - 1) * 12
        for i in range(3):
            out[i] = p[last + i]
        return
    k = 0
    if t > times[0]:
        k = np.searchsorted(times, t, side="right") - 1
    dt = max(t - times[k], 0.0)
    c = base + k * 12        # 4 powers x 3 columns per segment
    for i in range(3):
        out[i] = ((p[c + i] * dt + p[c + 3 + i]) * dt + p[c + 6 + i]) * dt + p[c + 9 + i]


@njit(cache=True)
def _controller(X, qa_ref, g, p, raw):
    """Unlimited PID + feed-forward torque; g = [kp(3), ki(3), kd(3), N, limit, feedforward,
    alpha]."""
    ff = np.zeros(3)
    if g[11] != 0.0:
        dy.gravity_feedforward(qa_ref, p, ff)
    for j in range(3):
        e = X[18 + j] / p[dy._N + j] - X[6 + j]
        raw[j] = g[j] * e + X[21 + j] + g[6 + j] * g[9] * (e - X[24 + j]) + ff[j]


@njit(cache=True)
def loop_rhs(t, X, t_left, ref, g, p, forms):
    """dX/dt of the closed loop; forms = [motor_form, friction_model]."""
    t = min(t, t_left)
    qa_ref = np.empty(3)
    _reference(t, ref, qa_ref)
    raw = np.empty(3)
    _controller(X, qa_ref, g, p, raw)
    tau = np.empty(3)
    for j in range(3):
        tau[j] = min(max(raw[j], -g[10]), g[10])
    dX = np.empty(N_STATES)
    dy.plant_derivatives(X[0:12], tau, p, int(forms[0]), int(forms[1]), np.zeros(3), dX[0:12])
    dy.refgen_derivatives(X[12:21], qa_ref, g[12], p, dX[12:21])
    for j in range(3):
        e = X[18 + j] / p[dy._N + j] - X[6 + j]
        push = g[3 + j] * e
        outward = (raw[j] > g[10] and push > 0.0) or (raw[j] < -g[10] and push < 0.0)
        dX[21 + j] = 0.0 if outward else push
        dX[24 + j] = g[9] * (e - X[24 + j])
    return dX


@njit(cache=True)
def loop_jacobian(t, X, t_left, ref, g, p, forms):
    """The analytic d(dX/dt)/dX (27 x 27) of `loop_rhs`."""
    t = min(t, t_left)
    qa_ref = np.empty(3)
    _reference(t, ref, qa_ref)
    raw = np.empty(3)
    _controller(X, qa_ref, g, p, raw)
    tau = np.empty(3)
    for j in range(3):
        tau[j] = min(max(raw[j], -g[10]), g[10])
    J = np.zeros((N_STATES, N_STATES))
    stick = np.zeros(3)
    dy.plant_jacobian(X[0:12], tau, p, int(forms[0]), int(forms[1]), stick, J[0:12, 0:12])
    Ju = np.zeros((12, 3))
    dy.plant_input_jacobian(X[0:12], tau, p, int(forms[0]), int(forms[1]), stick, Ju)
    A = np.zeros((18, 12))
    dy.refgen_jacobian(X[12:21], qa_ref, g[12], p, A)
    J[12:21, 12:21] = A[9:18, 0:9]
    for j in range(3):
        n = p[dy._N + j]
        kp, ki, kd, nf = g[j], g[3 + j], g[6 + j], g[9]
        if -g[10] <= raw[j] <= g[10]:          # tau_j = raw_j: through the motor row of the plant
            for i in range(12):
                b = Ju[i, j]
                if b != 0.0:
                    J[i, 18 + j] += b * (kp + kd * nf) / n      # e = z_j / n - qm_j
                    J[i, 6 + j] -= b * (kp + kd * nf)
                    J[i, 21 + j] += b
                    J[i, 24 + j] -= b * kd * nf
        e = X[18 + j] / n - X[6 + j]
        push = ki * e
        if not ((raw[j] > g[10] and push > 0.0) or (raw[j] < -g[10] and push < 0.0)):
            J[21 + j, 18 + j] = ki / n
            J[21 + j, 6 + j] = -ki
        J[24 + j, 18 + j] = nf / n
        J[24 + j, 6 + j] = -nf
        J[24 + j, 24 + j] = -nf
    return J


def reference_params(exp):
    """(ref vector, breakpoints) of the experiment: its step, or the planner's spline."""
    if isinstance(exp.reference, StepReference):
        r = exp.reference
        return np.concatenate([[0.0, r.t_step], r.initial, r.final]), ()
    times = np.asarray(exp.reference.time, float)
    spline = spline_params(times, exp.reference.q, clamped=True)
    return np.concatenate([[1.0], spline]), (times[0], times[-1])


def runner(exp):
    """A callable: one run of the limit at the experiment's tolerances; returns (qa, rhs calls);
    its steps() gives the solver steps of the last run."""
    ref, corners = reference_params(exp)
    g = np.concatenate([exp.kp, exp.ki, exp.kd, [exp.derivative_filter, exp.tau_limit,
                                                  float(exp.feedforward), exp.alpha]])
    p = np.asarray(exp.p, float)
    forms = np.array([exp.motor_form, exp.friction_model], float)
    X0 = np.concatenate([exp.plant_x0(), exp.refgen_w0(), np.zeros(6)])
    stops = [t for t in corners if 0.0 < t < exp.t_end] + [exp.t_end]
    n = int(np.floor(exp.t_end / GRID_S + 1e-9))
    grid = np.arange(n + 1) * GRID_S
    loop_rhs(0.0, X0, 1.0, ref, g, p, forms)               # load (or compile) before timing
    loop_jacobian(0.0, X0, 1.0, ref, g, p, forms)

    last = {"steps": 0}

    def run():
        t0, X, calls, steps = 0.0, X0, 0, 0
        for t_stop in stops:
            times = np.concatenate([[t0], grid[(grid > t0 + 1e-12) & (grid < t_stop - 1e-12)],
                                    [t_stop]])
            t_left = float(np.nextafter(t_stop, -np.inf))
            ys, info = odeint(loop_rhs, X, times, args=(t_left, ref, g, p, forms),
                              Dfun=loop_jacobian, tfirst=True, rtol=exp.rtol, atol=exp.atol,
                              mxstep=10**7, full_output=True, tcrit=[t_stop])
            if info["message"] != "Integration successful.":
                raise RuntimeError(f"limit: LSODA failed: {info['message']}")
            calls += int(info["nfe"][-1])
            steps += int(info["nst"][-1])
            t0, X = t_stop, ys[-1]
        last["steps"] = steps
        return X[0:3].copy(), calls
    run.steps = lambda: last["steps"]        # of the last run
    return run
