"""The robot plant linearized at rest (seed 4.46 to 4.49, 5.4): its operating point, the
linear model from the dynamics, and a FlexibleRobot block through the engine's generic
linearization (cosim.identify.linearize), whose Jacobian the block gives analytically."""
import numpy as np
import control

from cosim.identify.linearize import jacobian_fd, linearize, linearize_block

from . import dynamics


def robot_operating_point(qa0, p):
    """Rest state x0 (12) of the robot plant at arm angles qa0 (rad) and the motor torques tau0 (N.m) holding it."""
    x0, tau0 = np.empty(dynamics.N_STATES), np.empty(3)
    dynamics.equilibrium(np.asarray(qa0, float), p, x0)
    dynamics.gravity_feedforward(np.asarray(qa0, float), p, tau0)
    return x0, tau0


def linearize_robot(qa0, p, motor_form, friction_model, analytic=True):
    """The flexible robot plant (blocks/robot/dynamics.py) linearized at rest at arm angles qa0 (rad).

    States [qa, qad, qm, qmd] (12), inputs the motor torques tau[1..3] (N.m),
    outputs the motor angles qm[1..3] (rad, motor side), as the joint
    controller measures them. With ``analytic`` the state Jacobian is the
    model's own plant_jacobian (the Coulomb sign term counts as constant);
    otherwise finite differences. B is always by differences: the
    derivatives are linear in the torque, so they are exact there.
    """
    stick = np.zeros(3)
    x0, tau0 = robot_operating_point(qa0, p)

    def f(x, tau):
        dx = np.empty(dynamics.N_STATES)
        dynamics.plant_derivatives(np.ascontiguousarray(x), np.ascontiguousarray(tau), p, motor_form,
                                   friction_model, stick, dx)
        return dx

    def jacobian(x, tau):
        A = np.empty((dynamics.N_STATES, dynamics.N_STATES))
        dynamics.plant_jacobian(x, tau, p, motor_form, friction_model, stick, A)
        return A, jacobian_fd(lambda t: f(x, t), tau)

    names = [f"{s}[{j}]" for s in ("qa", "qad", "qm", "qmd") for j in (1, 2, 3)]
    C = np.zeros((3, dynamics.N_STATES))
    C[:, 6:9] = np.eye(3)
    sys = linearize(f, x0, tau0, jacobian=jacobian if analytic else None)
    return control.ss(sys.A, sys.B, C, np.zeros((3, 3)), states=names,
                      inputs=[f"tau[{j}]" for j in (1, 2, 3)], outputs=[f"qm[{j}]" for j in (1, 2, 3)])


def linearize_robot_block(block, analytic=True):
    """A FlexibleRobot block linearized at rest at its qa0 (its parameters, motor form and
    friction, motors slipping): torques tau[1..3] (N.m) to motor angles qm[1..3] (rad)."""
    _, tau0 = robot_operating_point(block.qa0, block.p_robot)
    return linearize_block(block, ["qm"], d=np.zeros(3), u=tau0, analytic=analytic)
