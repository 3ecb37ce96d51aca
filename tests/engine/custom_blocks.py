"""Small user blocks for the engine tests, referenced from diagram files by import path."""
import numpy as np

from cosim.block import Block, Param


class CountSource(Block):
    """An int32 output (a counter value), for dtype checks."""
    params = {"value": Param(3, kind="int")}

    def setup(self):
        self.add_output("y", 1, dtype="int32")

    def output(self, t, x, d, u):
        return (np.array([float(self.value)]),)


class Speed(Block):
    """A constant angular speed (rad/s), for unit checks."""
    params = {"w": Param(1.0, "rad/s")}

    def setup(self):
        self.add_output("w", 1, "rad/s")

    def output(self, t, x, d, u):
        return (np.array([self.w]),)


class Angle(Block):
    """A sink that needs an angle (rad); outputs it unchanged."""

    def setup(self):
        self.add_input("q", 1, "rad")
        self.add_output("y", 1, "rad")

    def output(self, t, x, d, u):
        return (u[0].copy(),)
