"""Two-mass model of one flexible joint (seed 4.46-4.49) and its grey-box fit.

Motor inertia J_m (kg.m^2, motor side) drives the arm inertia J_a (kg.m^2, arm
side) through a gear of ratio r (arm angle = r * motor angle) with stiffness k
(N.m/rad) and damping d (N.m.s/rad) on the arm side, and viscous friction f_m
(N.m.s/rad) on the motor. A torque balance on each half gives

    J_m qm'' = u - r (k (r qm - qa) + d (r qm' - qa')) - f_m qm'
    J_a qa'' =        k (r qm - qa) + d (r qm' - qa')

so with x = [r qm - qa, qm', qa'] (4.46), u = motor torque (N.m), y = qm' (rad/s):

    A = [[ 0,        r,                  -1      ],
         [-k r/J_m, -(d r^2 + f_m)/J_m,   d r/J_m],
         [ k/J_a,    d r/J_a,            -d/J_a  ]]

Rows 1 and 2 agree with the seed's 4.47. Its third row reads
[d/J_a, d r/J_a, -(d + J_a)/J_a], which cannot be right: column 1 must be the
spring term k/J_a (N.m/rad over kg.m^2 = 1/s^2; d/J_a is 1/s), and
-(d + J_a)/J_a adds an inertia to a damping. The arm's torque balance gives
[k/J_a, d r/J_a, -d/J_a]; an arm-side viscous friction f_a would make the last
entry -(d + f_a)/J_a, perhaps the symbol that became "J_a". This model, like
4.41, lumps all friction on the motor (f_a = 0). B = [0, 1/J_m, 0]^T (4.48)
and C = [0, 1, 0] (4.49) are right.

The grey-box fit estimates (J_m, J_a, k, d, f_m) with r known, from a logged
torque input and motor-speed output, by least squares on the simulated output
(the input is known only at the logged samples and joined linearly between
them, as the System Identification Toolbox's first-order hold does).
"""

from dataclasses import dataclass, astuple

import numpy as np
import scipy.optimize
import scipy.signal
import control

from cosim.errors import CosimError
from cosim_blocks.robot.identify.friction import read_table

PARAMETER_NAMES = ("J_m", "J_a", "k", "d", "f_m")


@dataclass(frozen=True)
class TwoMassParams:
    """Physical parameters of the two-mass model (SI).

    The defaults are an illustrative joint whose first resonance is near
    14.5 Hz, the first notch frequency of the ABB robot that seed 7.1 cites:
    the seed's motor inertia Imzz = 6.38e-5 kg.m^2 and gear ratio 0.5, an arm
    of 1e-3 kg.m^2 on a soft gear.
    """
    J_m: float = 6.38e-5
    J_a: float = 1.0e-3
    k: float = 1.7
    d: float = 1.0e-3
    f_m: float = 3.0e-4
    r: float = 0.5

    def vector(self):
        """The five fitted parameters as an array, in PARAMETER_NAMES order."""
        return np.array(astuple(self)[:5])


def state_space(p):
    """The two-mass model 4.46-4.49 (corrected third row) as a control.StateSpace.

    States [r qm - qa (rad), qm' (rad/s), qa' (rad/s)], input motor torque
    (N.m), output motor speed (rad/s).
    """
    A = np.array([[0.0, p.r, -1.0],
                  [-p.k * p.r / p.J_m, -(p.d * p.r ** 2 + p.f_m) / p.J_m, p.d * p.r / p.J_m],
                  [p.k / p.J_a, p.d * p.r / p.J_a, -p.d / p.J_a]])
    B = np.array([[0.0], [1.0 / p.J_m], [0.0]])
    C = np.array([[0.0, 1.0, 0.0]])
    return control.ss(A, B, C, np.zeros((1, 1)),
                      states=["twist", "qm_dot", "qa_dot"], inputs=["tau_m"], outputs=["qm_dot"])


def resonance_hz(p):
    """Natural frequency (Hz) of the lightly damped complex pole pair."""
    poles = np.linalg.eigvals(state_space(p).A)
    return float(np.max(np.abs(poles[np.abs(poles.imag) > 0]))) / (2 * np.pi)


def antiresonance_hz(p):
    """Frequency (Hz) of the zero pair sqrt(k/J_a) of torque to motor speed."""
    return float(np.sqrt(p.k / p.J_a)) / (2 * np.pi)


def sum_of_sines(t, frequencies, amplitude=1.0, rng=0):
    """Sum of unit sines at ``frequencies`` (Hz) with random phases, scaled to peak ``amplitude`` (N.m)."""
    phases = np.random.default_rng(rng).uniform(0, 2 * np.pi, len(frequencies))
    u = np.sum(np.sin(2 * np.pi * np.outer(t, frequencies) + phases), axis=1)
    return amplitude * u / np.max(np.abs(u))


def simulate(p, dt, u):
    """Motor speed (rad/s) at steps of dt (s) from rest, for torque samples u (N.m) joined linearly.

    This is the exact first-order-hold discretization (as scipy's
    cont2discrete 'foh'), computed per eigenmode of A so that each mode is a
    first-order recursion (scipy.signal.lfilter): no matrix exponential per
    call, which keeps the fits fast.
    """
    sys = state_space(p)
    lam, V = np.linalg.eig(sys.A)
    weight = (sys.C @ V).ravel() * np.linalg.solve(V, sys.B).ravel()
    x = lam * dt
    phi = np.exp(x)
    g1 = np.expm1(x) / lam                      # integral of e^(lam s) over one step
    g2 = (np.expm1(x) - x) / (lam * x)          # the same weighted by the input ramp s/dt
    u = np.asarray(u, float)
    y = np.zeros(u.size)
    for w, a, b1, b2 in zip(weight, phi, g1, g2):
        y += np.real(w * scipy.signal.lfilter([b2, b1 - b2], [1.0, -a], u))
    return y


@dataclass(frozen=True)
class Experiment:
    """Logged samples of one identification run: times (s), torque (N.m), motor speed (rad/s)."""
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray


def run_experiment(p, rate, duration=10.0, jitter=None, frequencies=None, amplitude=2e-3,
                   noise=0.01, rng=0, fine_dt=1e-4):
    """Simulate a sum-of-sines torque run of the true plant ``p`` and log it.

    The plant is simulated on a fine grid (``fine_dt`` s) with the continuous
    sum of sines (default 15 tones from 0.5 Hz to 40 Hz, peak ``amplitude``
    N.m); the logger samples torque and motor speed at ``rate`` Hz, or, with
    ``jitter`` = (low, high) Hz, at intervals drawn uniformly from
    1/high..1/low s (the seed's 8-14 Hz). Gaussian noise of ``noise`` times
    the speed's RMS is added to the logged speed.
    """
    rng = np.random.default_rng(rng)
    frequencies = np.geomspace(0.5, 40.0, 15) if frequencies is None else frequencies
    fine_t = np.arange(0.0, duration, fine_dt)
    fine_u = sum_of_sines(fine_t, frequencies, amplitude, rng)
    fine_y = simulate(p, fine_dt, fine_u)
    if jitter is None:
        t = np.arange(0.0, duration, 1.0 / rate)
    else:
        low, high = jitter
        steps = rng.uniform(1.0 / high, 1.0 / low, int(duration * high) + 1)
        t = np.concatenate([[0.0], np.cumsum(steps)])
        t = t[t < duration - fine_dt]
    index = np.round(t / fine_dt).astype(int)
    y = fine_y[index]
    y = y + noise * np.sqrt(np.mean(y ** 2)) * rng.standard_normal(y.size)
    return Experiment(t=fine_t[index], u=fine_u[index], y=y)


def predict(p, experiment, model_dt=None):
    """Model motor speed at the logged times, driving ``p`` with the logged torque joined linearly.

    Uniformly logged data are simulated at the log period; otherwise on a grid
    of ``model_dt`` s (default 1 ms) onto which the logged torque is interpolated.
    (The logged times are used as they are: the fit is not also blamed for jitter.)
    """
    t, u = experiment.t, experiment.u
    steps = np.diff(t)
    if steps.size and np.ptp(steps) <= 1e-9 * steps.mean():
        return simulate(p, steps.mean(), u)
    model_dt = 1e-3 if model_dt is None else model_dt
    grid = np.arange(0.0, t[-1] + model_dt / 2, model_dt)
    y = simulate(p, model_dt, np.interp(grid, t, u))
    return y[np.round(t / model_dt).astype(int)]


@dataclass(frozen=True)
class TwoMassFit:
    """Result of a grey-box fit: parameters, loss (mean squared output error, (rad/s)^2),
    normalized fit (1 - ||y - y_model|| / ||y - mean y||, 1 is perfect), solver status."""
    params: TwoMassParams
    loss: float
    fit: float
    success: bool

    def relative_errors(self, true):
        """|estimate - true| / true per parameter, in PARAMETER_NAMES order."""
        return np.abs(self.params.vector() - true.vector()) / np.abs(true.vector())


def fit_two_mass(experiment, r, initial, model_dt=None):
    """Grey-box fit of (J_m, J_a, k, d, f_m) to ``experiment`` with the gear ratio ``r`` known.

    ``initial`` is a TwoMassParams start point (its r is ignored). The search
    runs on the logarithms of the parameters (all positive, scales far apart)
    with scipy.optimize.least_squares on the output error.
    """
    y = experiment.y

    def params_of(z):
        return TwoMassParams(*np.exp(z), r=r)

    def residual(z):
        return predict(params_of(z), experiment, model_dt) - y

    z0 = np.log(initial.vector())
    result = scipy.optimize.least_squares(residual, z0, x_scale=1.0, method="trf",
                                          bounds=(z0 - 6.0, z0 + 6.0))
    error = result.fun
    fit = 1.0 - np.linalg.norm(error) / np.linalg.norm(y - y.mean())
    return TwoMassFit(params=params_of(result.x), loss=float(np.mean(error ** 2)), fit=float(fit),
                      success=bool(result.success))


def sampling_study(true, rates, initial, duration=10.0, noise=0.01, rng=0):
    """Fit quality against sampling rate: the seed's 7.1 failure.

    ``rates`` holds rates in Hz or (low, high) jitter ranges in Hz. Returns one
    dict per entry: 'sampling', 'samples', 'loss', 'fit', 'max_rel_error' and
    the fitted 'params'.
    """
    rows = []
    for rate in rates:
        jitter = tuple(rate) if np.ndim(rate) else None
        exp = run_experiment(true, rate=None if jitter else rate, jitter=jitter, duration=duration,
                             noise=noise, rng=rng)
        result = fit_two_mass(exp, true.r, initial)
        label = f"{jitter[0]:g}-{jitter[1]:g} Hz jittered" if jitter else f"{rate:g} Hz"
        rows.append({"sampling": label, "samples": exp.t.size, "loss": result.loss, "fit": result.fit,
                     "max_rel_error": float(result.relative_errors(true).max()), "params": result.params})
    return rows


def read_csv(path):
    """Read an identification log with columns time (s), torque (N.m), speed (rad/s)."""
    table = read_table(path)
    names = table.dtype.names or ()
    missing = [c for c in ("time", "torque", "speed") if c not in names]
    if missing:
        raise CosimError(f"{path}: two-mass data needs columns time, torque, speed; missing {', '.join(missing)}")
    return Experiment(t=table["time"] - table["time"][0], u=table["torque"], y=table["speed"])


def write_csv(path, experiment):
    """Write an Experiment as a CSV with columns time, torque, speed."""
    np.savetxt(path, np.column_stack([experiment.t, experiment.u, experiment.y]), delimiter=",",
               header="time,torque,speed", comments="", fmt="%.10g")


def bode_plot(systems, path, labels=None):
    """Bode magnitude and phase of torque to motor speed of each model in ``systems`` to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    omega = 2 * np.pi * np.geomspace(0.1, 200.0, 800)
    fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(6.5, 5))
    for i, p in enumerate(systems):
        mag, phase, _ = control.frequency_response(state_space(p), omega)
        label = labels[i] if labels else None
        ax_mag.loglog(omega / (2 * np.pi), np.squeeze(mag), label=label)
        ax_phase.semilogx(omega / (2 * np.pi), np.degrees(np.unwrap(np.squeeze(phase))))
    ax_mag.set_ylabel("|qm' / tau_m| [rad/s / N.m]")
    ax_phase.set_ylabel("phase [deg]")
    ax_phase.set_xlabel("frequency [Hz]")
    for ax in (ax_mag, ax_phase):
        ax.grid(True, which="both")
    if labels:
        ax_mag.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

