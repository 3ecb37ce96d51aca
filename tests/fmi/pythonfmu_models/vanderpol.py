"""The Van der Pol oscillator as a PythonFMU Co-Simulation model:
dx1/dt = x2, dx2/dt = mu (1 - x1^2) x2 - x1, outputs x[1], x[2] (a vector port x).
doStep integrates with classic RK4 on `substeps` equal sub-steps."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


def _rhs(mu, x1, x2):
    return x2, mu * (1.0 - x1 * x1) * x2 - x1


class VanDerPol(Fmi2Slave):
    description = "Van der Pol oscillator, RK4 inside doStep"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mu = 1.0
        self.substeps = 20
        self.x = [2.0, 0.0]
        self.register_variable(Real("mu", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Integer("substeps", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.tunable))
        for i in range(2):
            self.register_variable(Real(f"x[{i + 1}]", causality=Fmi2Causality.output,
                                        getter=lambda i=i: self.x[i]))

    def do_step(self, current_time, step_size):
        h = step_size / self.substeps
        x1, x2 = self.x
        for _ in range(self.substeps):
            k1 = _rhs(self.mu, x1, x2)
            k2 = _rhs(self.mu, x1 + h / 2 * k1[0], x2 + h / 2 * k1[1])
            k3 = _rhs(self.mu, x1 + h / 2 * k2[0], x2 + h / 2 * k2[1])
            k4 = _rhs(self.mu, x1 + h * k3[0], x2 + h * k3[1])
            x1 += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            x2 += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.x = [x1, x2]
        return True
