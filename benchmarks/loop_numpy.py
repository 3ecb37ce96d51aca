"""The closed loop's blocks as plain numpy functions, shared by the Python implementations.

Blocks (states; inputs -> outputs), angles in rad, torques in N.m:
  reference generator 5.1-5.4 (w, 9; qa_ref -> qm_ref, qad_ref, qadd_ref),
  joint controller (c = integral of I e (3, N.m), derivative filter (3); qm_ref, qm, qa_ref -> tau),
  flexible plant 4.44/4.45 (x = qa, qad, qm, qmd, 12; tau -> qa, qm).
M, C and G are the project's generated dynamics called as plain Python (`.py_func` of
the numba functions): nothing here is compiled.
"""
import numpy as np

from cosim_blocks.robot import dynamics_generated as gen
from cosim_blocks.robot.dynamics import FRICTION_COULOMB, FRICTION_SEED, FRICTION_VISCOUS, MOTOR_SEED
from cosim_blocks.robot.parameters import PARAM_INDEX

_rigid_terms = gen.rigid_terms.py_func
_gravity = gen.gravity.py_func


def _vec(p, stem):
    i = PARAM_INDEX[f"{stem}1"]
    return p[i:i + 3].copy()


class LoopBlocks:
    """Equations of the three blocks of one experiment, with their work buffers; M, C, G
    from `rigid_terms(qa, qad, p, M, C, G)` and `gravity(qa, p, G)` (default: the generated
    functions as plain Python)."""

    def __init__(self, exp, rigid_terms=_rigid_terms, gravity=_gravity):
        self.exp = exp
        self.rigid_terms, self.gravity = rigid_terms, gravity
        p = self.p = np.asarray(exp.p, float)
        self.n, self.K, self.D, self.Im = (_vec(p, s) for s in ("n", "K", "D", "Imzz"))
        friction = {FRICTION_SEED: ("Ffric", None), FRICTION_VISCOUS: ("c", None),
                    FRICTION_COULOMB: ("b", "a")}[exp.friction_model]
        self.fv = _vec(p, friction[0])
        self.fc = _vec(p, friction[1]) if friction[1] else np.zeros(3)
        self.motor_gain = self.n ** 2 / self.Im if exp.motor_form == MOTOR_SEED else self.n / self.Im
        self.kp, self.ki, self.kd = (np.broadcast_to(np.asarray(v, float), (3,)).copy()
                                     for v in (exp.kp, exp.ki, exp.kd))
        self.N, self.alpha, self.limit = float(exp.derivative_filter), exp.alpha, exp.tau_limit
        self.M, self.C, self.G = np.empty(9), np.empty(3), np.empty(3)

    # -- reference generator --------------------------------------------------------------
    def refgen_out(self, w, qa_ref):
        """qm_ref (motor side), qad_ref, qadd_ref."""
        qad_ref = (qa_ref - w[0:3]) / self.alpha
        return w[6:9] / self.n, qad_ref, (qad_ref - w[3:6]) / self.alpha

    def refgen_der(self, w, qa_ref):
        _, qad_ref, qadd_ref = self.refgen_out(w, qa_ref)
        M, C, G = self.M, self.C, self.G
        self.rigid_terms(qa_ref, qad_ref, self.p, M, C, G)
        demand = M.reshape(3, 3) @ qadd_ref + C + G + self.K * qa_ref + self.D * qad_ref
        return np.concatenate([qad_ref, qadd_ref, (demand - self.K * w[6:9]) / self.D])

    # -- joint controller -----------------------------------------------------------------
    def _demand(self, c, qm_ref, qm, qa_ref):
        e = qm_ref - qm
        raw = self.kp * e + c[0:3] + self.kd * self.N * (e - c[3:6])
        if self.exp.feedforward:
            self.gravity(qa_ref, self.p, self.G)
            raw = raw + self.n * self.G
        return e, raw

    def controller_out(self, c, qm_ref, qm, qa_ref):
        """tau: PID on e = qm_ref - qm plus feed-forward n G(qa_ref), limited to +-limit."""
        _, raw = self._demand(c, qm_ref, qm, qa_ref)
        return np.minimum(np.maximum(raw, -self.limit), self.limit)

    def controller_der(self, c, qm_ref, qm, qa_ref):
        e, raw = self._demand(c, qm_ref, qm, qa_ref)
        push = self.ki * e           # clamping anti-windup: hold while saturated and pushing out
        winding = ((raw > self.limit) & (push > 0)) | ((raw < -self.limit) & (push < 0))
        return np.concatenate([np.where(winding, 0.0, push), self.N * (e - c[3:6])])

    # -- plant --------------------------------------------------------------------------------
    def plant_der(self, x, tau):
        n = self.n
        qa, qad, qm, qmd = x[0:3], x[3:6], x[6:9], x[9:12]
        M, C, G = self.M, self.C, self.G
        self.rigid_terms(qa, qad, self.p, M, C, G)
        spring = self.K * (qa - n * qm) + self.D * (qad - n * qmd)
        v = n * qmd
        friction = self.fv * v + self.fc * np.sign(v)
        qadd = np.linalg.solve(M.reshape(3, 3), -C - G - spring)
        return np.concatenate([qad, qadd, qmd, self.motor_gain * (tau / n + spring - friction)])

    # -- initial states -------------------------------------------------------------------
    def x0(self):
        return self.exp.plant_x0()

    def w0(self):
        return self.exp.refgen_w0()

    def c0(self):
        return np.zeros(6)
