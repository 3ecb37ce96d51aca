"""FlexibleRobot: the three-axis flexible-joint robot (seed 4.42-4.45, Appendix C).

Input tau (3, N.m): motor torques. Outputs qa, qad (arm side, rad, rad/s) and
qm, qmd (motor side, rad, rad/s). Twelve states [qa, qad, qm, qmd]; it starts
at rest in static equilibrium at the arm angles qa0 (K (qa0 - n qm0) + G(qa0) = 0,
held by tau = n G(qa0)).

motor_form "seed" is Appendix C's literal motor equation (B = Imzz/n^2 with
torque tau/n, integrated as the motor-side angle: n times the acceleration of
a consistent model, i.e. a motor of inertia Imzz/n); "consistent" is the
link-side model Imzz qmdd = tau + n (K e + D ed - F), e = qa - n qm. The seed's
figures are made with the literal form. See blocks/robot/dynamics.py.

friction: "seed" Appendix C's viscous Ffric, "viscous" (6.2), "coulomb" (6.1,
Coulomb + viscous). Coulomb friction keeps a stick/slip mode per motor in the
discrete state d (1 stuck, 0 slipping): a slipping motor fires an event when
its speed crosses zero, a stuck one when the torque on it crosses the
break-away level a (6.1); `on_event` then decides stick or slip.
"""
import numpy as np
from numba import njit

from cosim.block import Block, Kernel, Param
from cosim.errors import ParameterError

from . import dynamics as dy
from .parameters import NP, PARAM_INDEX, load_parameters

MOTOR_FORMS = {"seed": dy.MOTOR_SEED, "consistent": dy.MOTOR_CONSISTENT}
FRICTIONS = {"viscous": dy.FRICTION_VISCOUS, "coulomb": dy.FRICTION_COULOMB, "seed": dy.FRICTION_SEED}
SPEED_BAND = 1e-6   # rad/s: a slipping motor this slow counts as at rest at an event
_A = PARAM_INDEX["a1"]


@njit(cache=True)
def _plant_output(t, x, d, u, p, y):
    for i in range(12):         # a loop, not y[:] = x: numba compiles no shape-error path
        y[i] = x[i]


@njit(cache=True)
def _plant_derivative(t, x, d, u, p, dx):
    dy.plant_derivatives(x, u, p[:NP], int(p[NP]), int(p[NP + 1]), d, dx)


@njit(cache=True)
def _plant_jacobian(t, x, d, u, p, A):
    for i in range(12):
        A[i, i] = 1.0                                   # y = x
    dy.plant_jacobian(x, u, p[:NP], int(p[NP]), int(p[NP + 1]), d, A[12:24, 0:12])
    dy.plant_input_jacobian(x, u, p[:NP], int(p[NP]), int(p[NP + 1]), d, A[12:24, 12:15])


@njit(cache=True)
def _plant_zero_crossings(t, x, d, u, p, z):
    held = np.empty(3)
    dy.stick_torque(x, u, p[:NP], int(p[NP + 1]), held)
    for j in range(3):
        if d[j] != 0.0:
            z[j] = p[_A + j] - abs(held[j])     # stuck: break-away when |torque| reaches a
        else:
            z[j] = x[9 + j]                     # slipping: the motor speed crosses zero


def robot_parameters(overrides, scales, where):
    """The flat parameter vector with a block's overrides and scales applied."""
    for name, value in (("overrides", overrides), ("scales", scales)):
        if not isinstance(value, dict):
            raise ParameterError(f"{where}, parameter '{name}': must be a table of "
                                 f"robot parameter names, got {value!r}")
    try:
        return load_parameters(overrides=overrides, scales=scales).vector
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None


class FlexibleRobot(Block):
    """Flexible-joint robot: motor torques tau (N.m) -> arm and motor angles (rad) and speeds (rad/s)."""

    params = {
        "qa0": Param([0.0, 0.0, 0.0], "rad", "arm angles of the initial static equilibrium", size=3),
        "motor_form": Param("seed", kind="choice", choices=tuple(MOTOR_FORMS),
                            doc="'seed': Appendix C's literal motor equation; 'consistent': link-side model"),
        "friction": Param("seed", kind="choice", choices=tuple(FRICTIONS),
                          doc="'seed': Appendix C's Ffric; 'viscous': (6.2); 'coulomb': (6.1)"),
        "overrides": Param({}, kind="any", doc="robot parameter values by name, e.g. {L2 = 0.26}"),
        "scales": Param({}, kind="any", doc="robot parameter factors by name, e.g. {m2 = 1.25}"),
    }

    def setup(self):
        where = f"block '{self.name}' ({self.type_name()})"
        self.p_robot = robot_parameters(self.overrides, self.scales, where)
        self.friction_model = FRICTIONS[self.friction]
        self.add_input("tau", 3, "N.m", doc="motor torques")
        for name, unit in (("qa", "rad"), ("qad", "rad/s"), ("qm", "rad"), ("qmd", "rad/s")):
            self.add_output(name, 3, unit, feedthrough=False)
        x0 = np.empty(12)
        dy.equilibrium(np.asarray(self.qa0, dtype=float), self.p_robot, x0)
        names = [f"{s}[{j}]" for s in ("qa", "qad", "qm", "qmd") for j in (1, 2, 3)]
        self.add_states(12, x0, names)
        coulomb = self.friction_model == dy.FRICTION_COULOMB
        self.add_discrete_states([1.0, 1.0, 1.0] if coulomb else [0.0, 0.0, 0.0])
        self.n_zero_crossings = 3 if coulomb else 0
        self.wants_step_completed = coulomb
        self.p = np.concatenate([self.p_robot, [MOTOR_FORMS[self.motor_form], self.friction_model]])

    def kernel(self):
        coulomb = self.friction_model == dy.FRICTION_COULOMB
        return Kernel(output=_plant_output, derivative=_plant_derivative, params=self.p,
                      jacobian=_plant_jacobian, zero_crossings=_plant_zero_crossings if coulomb else None)

    def c_model(self):
        """This plant as C code for FMU export (fmus/robot/robot_cmodel.py)."""
        from cosim_fmus.robot.robot_cmodel import robot_c_model
        return robot_c_model(self)

    def jacobian(self, t, x, d, u):
        """(A, B): the analytic state Jacobian of dynamics.plant_jacobian (the Coulomb sign term
        counts as constant) and the torque Jacobian by central differences (exact: the
        derivatives are linear in the torque)."""
        from cosim.identify.linearize import jacobian_fd

        x = np.ascontiguousarray(x, dtype=float)
        tau = np.ascontiguousarray(u[0], dtype=float)
        form, stick = int(self.p[NP]), np.ascontiguousarray(d, dtype=float)
        A = np.empty((12, 12))
        dy.plant_jacobian(x, tau, self.p_robot, form, self.friction_model, stick, A)

        def f(torque):
            dx = np.empty(12)
            dy.plant_derivatives(x, np.ascontiguousarray(torque), self.p_robot, form, self.friction_model,
                                 stick, dx)
            return dx

        return A, jacobian_fd(f, tau)

    def c_code(self):
        """This plant as a block fragment (blocks/robot/c/flexible_robot.c) around the C model
        of its own FMU (fmus/robot/robot_model.c): the same parameters, states and modes."""
        from .ccode import plant_fragment
        return plant_fragment(self.c_model())

    def _held(self, x, u):
        held = np.empty(3)
        dy.stick_torque(x, np.asarray(u[0], dtype=float), self.p_robot, self.friction_model, held)
        return held

    def on_event(self, t, x, d, u):
        """Stick a slipping motor that comes to rest with |torque| <= a; free a stuck one past a."""
        if self.friction_model != dy.FRICTION_COULOMB:
            return x, d
        x, d = x.copy(), d.copy()
        a = self.p_robot[_A:_A + 3]
        for j in range(3):
            if d[j] == 0.0 and abs(x[9 + j]) <= SPEED_BAND:
                x[9 + j] = 0.0
        held = self._held(x, u)
        for j in range(3):
            if d[j] != 0.0 and abs(held[j]) >= a[j]:
                d[j] = 0.0
            elif d[j] == 0.0 and x[9 + j] == 0.0 and abs(held[j]) < a[j]:
                d[j] = 1.0
        return x, d

    def step_completed(self, t, x, d, u):
        """Ask for an event if a stuck motor carries more than its break-away torque
        (e.g. from the first instant, where no zero crossing can be seen)."""
        if self.friction_model != dy.FRICTION_COULOMB or not np.any(d):
            return False
        held = self._held(x, u)
        return bool(np.any((d != 0.0) & (np.abs(held) > self.p_robot[_A:_A + 3])))
