"""The NI 9514 axes as the emulator runs them: a SoftMotion-style position loop
per axis on the flexible robot plant, in fixed servo ticks (seed 5.4, Figure 21).

Each servo tick dt (0.1 ms in the emulator) of each enabled axis:
  profile  p <- p + clamp(target - p, -vmax*dt, vmax*dt)       (speed-limited move)
  error    e  = p - qm                                          (rad, motor side)
  torque   tau = Kp e + Ki int(e) + Kd de/dt - Kv qmd + Kvff dp/dt, |tau| <= tau_max
then the plant is integrated over the tick with the torque held, by n_sub
classical RK4 substeps (of at most 0.1 ms in the emulator: the plant's
eigenvalues near -2000 and -200 +- 1800j rad/s lie well inside RK4's stability
region at that step).
A disabled axis has its motor brake engaged (motor angle held, zero torque);
the arm still swings on the joint spring. Enabling releases the brakes
bumplessly (the integrators start at the torque the brakes held).

Optional backlash: a dead zone of total width `backlash` (rad, arm side) in the
joint deflection qa - n*qm; inside the gap no spring or damper torque passes.

The plant is blocks/robot/dynamics.py's `plant_derivatives`, x = [qa(3), qad(3),
qm(3), qmd(3)] (rad, rad/s), whose joint coupling is K(qa - n qm) + D(qad - n qmd).
"""

import numba
import numpy as np

from ..dynamics import plant_derivatives

# Rows of the gains array (one column per axis).
KP, KI, KD, KV, KVFF, VMAX, TAU_MAX = range(7)
# Slices of the controller state array c.
PROF, TARGET, INTEG, EPREV, TAU = (slice(3 * k, 3 * k + 3) for k in range(5))
N_CTL = 15


@numba.njit(cache=True)
def _rhs(x, tau, p, opts, stick, gear, half_gap, brake, dx, xs, dxs):
    """dx of the plant with optional backlash and the motor brake (xs: 2x12, dxs: 12 work)."""
    gap = half_gap[0] != 0.0 or half_gap[1] != 0.0 or half_gap[2] != 0.0
    xs[0, :] = x
    xs[1, :] = x
    if gap:
        for j in range(3):
            n = gear[j]
            delta = x[j] - n * x[6 + j]
            contact = True
            if delta > half_gap[j]:
                dz = delta - half_gap[j]
            elif delta < -half_gap[j]:
                dz = delta + half_gap[j]
            else:
                dz = 0.0
                contact = False
            # the arm sees a motor at (qa - dz)/n; the motor sees an arm at n qm + dz
            xs[0, 6 + j] = (x[j] - dz) / n
            xs[1, j] = n * x[6 + j] + dz
            if not contact:  # no damper torque across the gap
                xs[0, 9 + j] = x[3 + j] / n
                xs[1, 3 + j] = n * x[9 + j]
    for k in range(2 if gap else 1):
        plant_derivatives(xs[k], tau, p, opts[0], opts[1], stick, dxs)
        if k == 0:
            dx[:] = dxs
        else:  # the motor part from the second evaluation
            for j in range(3):
                dx[9 + j] = dxs[9 + j]
    for j in range(3):
        dx[6 + j] = x[9 + j]
        if brake[j]:
            dx[6 + j] = 0.0
            dx[9 + j] = 0.0


# Classical RK4: stage k evaluates at x + A[k] h dx_{k-1}; the step adds h sum(W[k] dx_k).
_RK4_A = np.array([0.0, 0.5, 0.5, 1.0])
_RK4_W = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0


@numba.njit(cache=True)
def servo_ticks(n_ticks, x, c, enabled, gains, p, opts, stick, gear, half_gap, dt,
                n_sub):
    """Advance n_ticks servo ticks of length dt (s); x and c are updated in place."""
    tau = np.zeros(3)
    dx = np.zeros(12)
    acc = np.empty(12)
    xk = np.empty(12)
    xs = np.empty((2, 12))
    dxs = np.empty(12)
    brake = np.zeros(3, dtype=np.bool_)
    h = dt / n_sub
    for _ in range(n_ticks):
        for j in range(3):
            qm = x[6 + j]
            if enabled[j]:
                brake[j] = False
                step = c[3 + j] - c[j]
                lim = gains[VMAX, j] * dt
                if step > lim:
                    step = lim
                elif step < -lim:
                    step = -lim
                c[j] += step
                e = c[j] - qm
                de = (e - c[9 + j]) / dt
                c[9 + j] = e
                u = (gains[KP, j] * e + gains[KI, j] * c[6 + j] + gains[KD, j] * de
                     - gains[KV, j] * x[9 + j] + gains[KVFF, j] * step / dt)
                umax = gains[TAU_MAX, j]
                if u > umax:
                    u = umax
                elif u < -umax:
                    u = -umax
                else:  # integrate only when not saturated (anti-windup)
                    c[6 + j] += e * dt
                tau[j] = u
            else:
                brake[j] = True
                x[9 + j] = 0.0
                c[j] = qm
                c[6 + j] = 0.0
                c[9 + j] = 0.0
                tau[j] = 0.0
            c[12 + j] = tau[j]
        for _s in range(n_sub):
            acc[:] = 0.0
            for k in range(4):
                for i in range(12):
                    xk[i] = x[i] + _RK4_A[k] * h * dx[i]
                _rhs(xk, tau, p, opts, stick, gear, half_gap, brake, dx, xs, dxs)
                for i in range(12):
                    acc[i] += _RK4_W[k] * dx[i]
            for i in range(12):
                x[i] += h * acc[i]


class ServoAxes:
    """Three position-controlled axes on the robot plant; angles in rad, motor side.

    p: the plant's parameter vector (blocks/robot/parameters.py);
    opts: (motor_form, friction_model), stick_mode is 0 (motors always slip);
    gear: link/motor ratios n; x0: initial plant state (12); gains: dict of
    per-axis values kp, ki, kd, kv, kvff, vmax (rad/s), tau_max (N.m);
    backlash: total gear play (rad, arm side); dt: servo tick (s).
    """

    def __init__(self, p, opts, gear, x0, gains, backlash=0.0, dt=1e-4, n_sub=1,
                 in_position_tol=0.01):
        self.p = np.asarray(p, dtype=np.float64)
        self.opts = np.asarray(opts, dtype=np.int64)
        self.stick = np.zeros(3)
        self.gear = np.asarray(gear, dtype=np.float64)
        self.x = np.array(x0, dtype=np.float64)
        self.gains = np.array([np.broadcast_to(np.asarray(gains[k], dtype=np.float64), 3)
                               for k in ("kp", "ki", "kd", "kv", "kvff", "vmax", "tau_max")])
        self.half_gap = np.broadcast_to(np.asarray(backlash, dtype=np.float64) / 2.0, 3).copy()
        self.dt = float(dt)
        self.n_sub = int(n_sub)
        self.in_position_tol = float(in_position_tol)
        self.c = np.zeros(N_CTL)
        self.c[PROF] = self.x[6:9]
        self.c[TARGET] = self.x[6:9]
        self.enabled = np.zeros(3, dtype=np.bool_)
        self.ticks = 0

    def advance(self, n_ticks):
        """Run n_ticks servo ticks."""
        if n_ticks > 0:
            servo_ticks(int(n_ticks), self.x, self.c, self.enabled, self.gains,
                        self.p, self.opts, self.stick, self.gear, self.half_gap, self.dt,
                        self.n_sub)
            self.ticks += int(n_ticks)

    def enable(self):
        """Release the brakes bumplessly and hold the present motor angles.

        The integrators start at the torque the brakes were holding, so the arms do
        not sag when they open."""
        if not self.enabled.all():
            ki = self.gains[KI]
            self.c[INTEG] = np.divide(self.holding_torque(), ki, out=np.zeros(3), where=ki > 0)
            self.c[PROF] = self.x[6:9]
            self.c[TARGET] = self.x[6:9]
            self.c[EPREV] = 0.0
            self.enabled[:] = True

    def holding_torque(self):
        """Motor torques (N.m) that keep the motors still in the present state (backlash
        included): the motor accelerations are affine in the torques, one axis each."""
        acc = []
        for tau in (np.zeros(3), np.ones(3)):
            dx = np.empty(12)
            _rhs(self.x, tau, self.p, self.opts, self.stick, self.gear, self.half_gap,
                 np.zeros(3, dtype=np.bool_), dx, np.empty((2, 12)), np.empty(12))
            acc.append(dx[9:12])
        return -acc[0] / (acc[1] - acc[0])

    def disable(self):
        """Engage the brakes (zero torque, motor angles held)."""
        self.enabled[:] = False

    def stop(self):
        """End any move: the target becomes the present profile position."""
        self.c[TARGET] = self.c[PROF]

    def set_target(self, j, q):
        """Set-point of axis j (0-based), rad on the motor side."""
        self.c[3 + j] = q

    @property
    def qm(self):
        """Motor angles (rad)."""
        return self.x[6:9].copy()

    @property
    def qmd(self):
        """Motor speeds (rad/s)."""
        return self.x[9:12].copy()

    @property
    def qa(self):
        """Arm angles (rad)."""
        return self.x[0:3].copy()

    @property
    def target(self):
        """Set-points (rad)."""
        return self.c[TARGET].copy()

    @property
    def torque(self):
        """Motor torques of the last tick (N.m)."""
        return self.c[TAU].copy()

    @property
    def following_error(self):
        """Profile position minus motor angle (rad)."""
        return self.c[PROF] - self.x[6:9]

    @property
    def moving(self):
        """True per axis while the profile has not reached its target."""
        return self.enabled & (self.c[PROF] != self.c[TARGET])

    @property
    def in_position(self):
        """True per axis when the move is done and the motor is within tolerance."""
        return (self.enabled & (self.c[PROF] == self.c[TARGET])
                & (np.abs(self.c[TARGET] - self.x[6:9]) < self.in_position_tol))
