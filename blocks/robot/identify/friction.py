"""Friction identification from constant-speed runs (seed 4.5.2, results 6.1/6.2).

At constant speed with gravity removed the torque balance reduces to
F(qm_dot) = tau (4.51). Two models are fitted per axis by linear least squares:

* 4.52, Coulomb plus viscous: tau = a*sign(w) + b*w
* 4.53, viscous only:         tau = c*w

with w the motor speed (rad/s) and tau the measured torque (N.m).

Data file (CSV, header row required): columns ``axis`` (1-based joint number),
``speed`` (motor speed, rad/s) and ``torque`` (mean torque at that speed, N.m);
other columns are ignored, so a log of several axes fits in one file.
"""

from dataclasses import dataclass

import numpy as np

from cosim.errors import CosimError, ParameterError

# Seed 6.1 (Coulomb a in N.m, viscous b in N.m.s/rad) and 6.2 (viscous c), axes 1..3.
SEED_COULOMB_VISCOUS = {1: (0.29196, 0.015743), 2: (0.1905, 0.19194), 3: (0.18099, 0.014088)}
SEED_VISCOUS = {1: 0.08356, 2: 0.33343, 3: 0.053467}


def consistent_speeds(n, a, b, c):
    """n evenly spaced speeds W/n, 2W/n, ..., W (rad/s) on which the viscous fit of a*sign(w) + b*w is c.

    A least-squares line through the origin fitted to a + b w has slope
    c = b + a * sum(w) / sum(w^2); for w_i = i W / n that ratio is
    n sum(i) / (sum(i^2) W), which fixes W.
    """
    i = np.arange(1, n + 1)
    W = n * i.sum() / ((i ** 2).sum() * (c - b) / a)
    return i * W / n


# Speeds of the constant-speed runs (rad/s). The seed's two fits (6.1 and 6.2) are of the
# same data, which fixes each axis' speed range: with 10, 4 and 8 runs (Figure 27: axis 2
# has 4 points up to about 1.8 rad/s) the ranges come out as 6.15, 1.79 and 6.49 rad/s.
SEED_SPEEDS = {axis: consistent_speeds(n, *SEED_COULOMB_VISCOUS[axis], SEED_VISCOUS[axis])
               for axis, n in ((1, 10), (2, 4), (3, 8))}


@dataclass(frozen=True)
class FrictionFit:
    """Least-squares fit of one friction model to one axis.

    ``names`` name the parameters in ``values`` (N.m for a, N.m.s/rad for b, c),
    ``std_errors`` are their standard errors from the residual covariance
    s^2 (X^T X)^-1 with s^2 = SSres / (n - p); ``r_squared`` is 1 - SSres/SStot
    (SStot about the mean torque); ``rms`` the root-mean-square residual (N.m).
    """
    model: str
    names: tuple
    values: np.ndarray
    std_errors: np.ndarray
    r_squared: float
    rms: float

    def __getitem__(self, name):
        return float(self.values[self.names.index(name)])

    def predict(self, speed):
        """Friction torque (N.m) of this model at motor speed ``speed`` (rad/s)."""
        return _regressors(self.model, np.asarray(speed, float)) @ self.values


def _regressors(model, speed):
    if model == "coulomb_viscous":
        return np.column_stack([np.sign(speed), speed])
    if model == "viscous":
        return speed[:, None]
    raise ParameterError(f"unknown friction model {model!r} (use 'coulomb_viscous' or 'viscous')")


_NAMES = {"coulomb_viscous": ("a", "b"), "viscous": ("c",)}


def fit_friction(speed, torque, model="coulomb_viscous"):
    """Fit friction model 4.52 ('coulomb_viscous') or 4.53 ('viscous') to one axis."""
    speed = np.asarray(speed, float).ravel()
    torque = np.asarray(torque, float).ravel()
    if speed.shape != torque.shape:
        raise CosimError(f"friction data: {speed.size} speeds but {torque.size} torques")
    X = _regressors(model, speed)
    n, p = X.shape
    if n <= p:
        raise CosimError(f"friction data: {n} points cannot fit the {p} parameters of model {model!r}")
    values, *_ = np.linalg.lstsq(X, torque, rcond=None)
    residual = torque - X @ values
    ss_res = float(residual @ residual)
    ss_tot = float(np.sum((torque - torque.mean()) ** 2))
    covariance = ss_res / (n - p) * np.linalg.inv(X.T @ X)
    return FrictionFit(model=model, names=_NAMES[model], values=values,
                       std_errors=np.sqrt(np.diag(covariance)),
                       r_squared=1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan"),
                       rms=float(np.sqrt(ss_res / n)))


def fit_axes(data):
    """Fit both models to every axis of ``data`` ({axis: (speed, torque)}).

    Returns {axis: {"coulomb_viscous": FrictionFit, "viscous": FrictionFit}}.
    """
    return {axis: {model: fit_friction(speed, torque, model) for model in _NAMES}
            for axis, (speed, torque) in sorted(data.items())}


def read_csv(path):
    """Read constant-speed data (columns axis, speed, torque) into {axis: (speed, torque)}."""
    table = read_table(path)
    names = table.dtype.names or ()
    missing = [c for c in ("axis", "speed", "torque") if c not in names]
    if missing:
        raise CosimError(f"{path}: friction data needs columns axis, speed, torque; missing {', '.join(missing)}")
    axes = table["axis"].astype(int)
    return {int(a): (table["speed"][axes == a], table["torque"][axes == a]) for a in np.unique(axes)}


def read_table(path):
    """A CSV file with a header row as a numpy structured array; a missing or empty file is a CosimError."""
    try:
        table = np.genfromtxt(path, delimiter=",", names=True, dtype=float, encoding="utf-8")
    except OSError:
        raise CosimError(f"{path}: data file not found") from None
    if table.size == 0 or table.dtype.names is None:
        raise CosimError(f"{path}: no data rows under a header row")
    return np.atleast_1d(table)


def write_csv(path, data):
    """Write {axis: (speed, torque)} as a CSV with columns axis, speed, torque."""
    rows = [(axis, s, t) for axis, (speed, torque) in sorted(data.items()) for s, t in zip(speed, torque)]
    np.savetxt(path, np.array(rows, float), delimiter=",", header="axis,speed,torque",
               comments="", fmt=["%d", "%.9g", "%.9g"])


def generate(model="coulomb_viscous", noise=0.005, speeds=None, rng=None):
    """Synthetic constant-speed data {axis: (speed, torque)} from the seed's friction.

    ``model`` 'coulomb_viscous' uses 6.1, 'viscous' uses 6.2; ``noise`` is the
    standard deviation (N.m) of Gaussian noise added to each mean torque;
    ``speeds`` maps axis to motor speeds (rad/s), default SEED_SPEEDS (on
    which a viscous fit to 6.1 gives 6.2); ``rng`` a numpy Generator or seed.
    """
    rng = np.random.default_rng(rng)
    speeds = SEED_SPEEDS if speeds is None else speeds
    params = SEED_COULOMB_VISCOUS if model == "coulomb_viscous" else SEED_VISCOUS
    data = {}
    for axis, speed in speeds.items():
        speed = np.asarray(speed, float)
        values = np.atleast_1d(params[axis])
        torque = _regressors(model, speed) @ values + noise * rng.standard_normal(speed.size)
        data[axis] = (speed, torque)
    return data


def plot(data, fits, path):
    """Plot measured torque and both fitted models per axis, like Figures 26-28, to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes_ids = sorted(data)
    fig, axs = plt.subplots(1, len(axes_ids), figsize=(4.5 * len(axes_ids), 3.8), squeeze=False)
    for ax, axis in zip(axs[0], axes_ids):
        speed, torque = data[axis]
        grid = np.linspace(min(0.0, speed.min()), speed.max(), 200)
        ax.plot(speed, torque, "ko", label="measured")
        cv, v = fits[axis]["coulomb_viscous"], fits[axis]["viscous"]
        ax.plot(grid, cv.predict(grid), "r-",
                label=f"4.52: {cv['a']:.4g} sign(w) + {cv['b']:.4g} w  (R²={cv.r_squared:.3f})")
        ax.plot(grid, v.predict(grid), "b-", label=f"4.53: {v['c']:.4g} w  (R²={v.r_squared:.3f})")
        ax.set_title(f"Friction models, axis {axis}")
        ax.set_xlabel("motor speed w [rad/s]")
        ax.set_ylabel("torque [N.m]")
        ax.grid(True)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
