"""Dahlquist's test equation dx/dt = -k x + u as a PythonFMU Co-Simulation model.

Each doStep advances x exactly for the input held over the step:
x(t + h) = exp(-k h) x(t) + (1 - exp(-k h)) u / k.  `fail_at` >= 0 makes doStep raise at
that time (to test how a failing FMU is reported)."""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Dahlquist(Fmi2Slave):
    description = "dx/dt = -k x + u, stepped exactly"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.x0 = 1.0
        self.fail_at = -1.0
        self.u = 0.0
        self.x = self.x0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        if 0.0 <= self.fail_at <= current_time:
            raise RuntimeError(f"Dahlquist failed on purpose at t = {current_time}")
        decay = math.exp(-self.k * step_size)
        self.x = decay * self.x + (1.0 - decay) * self.u / self.k
        return True
