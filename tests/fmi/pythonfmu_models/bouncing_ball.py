"""A bouncing ball as a PythonFMU Co-Simulation model: free fall under gravity g (m/s2)
from height h0 (m), bouncing on the floor h = 0 with restitution e.  doStep solves the
flight exactly, bounces inside the step included.  Outputs: h (m), v (m/s), the number of
bounces (Integer) and whether the ball rises (Boolean)."""
import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class BouncingBall(Fmi2Slave):
    description = "bouncing ball, exact flights"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.g = 9.81
        self.e = 0.8
        self.h0 = 1.0
        self.h = self.h0
        self.v = 0.0
        self.bounces = 0
        self.rising = False
        for name in ("g", "e", "h0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("h", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))
        self.register_variable(Integer("bounces", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("rising", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def exit_initialization_mode(self):
        self.h, self.v = self.h0, 0.0

    def do_step(self, current_time, step_size):
        left = step_size
        while True:
            # time to reach the floor: h + v s - g s^2 / 2 = 0
            s = (self.v + math.sqrt(self.v * self.v + 2.0 * self.g * self.h)) / self.g
            if s > left:
                break
            left -= s
            self.v = self.e * (self.g * s - self.v)
            self.h = 0.0
            self.bounces += 1
        self.h += self.v * left - 0.5 * self.g * left * left
        self.v -= self.g * left
        self.rising = self.v > 0.0
        return True
