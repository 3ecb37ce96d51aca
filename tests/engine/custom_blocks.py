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


class FileConstant(Block):
    """y = the numbers in a text file (a path relative to the diagram file)."""
    params = {"path": Param("", kind="path"), "scale": Param(1.0, min=0.0),
              "enabled": Param(True, kind="bool"), "offsets": Param([0.0, 0.0], size=2)}

    def setup(self):
        self.y = np.loadtxt(self.path, ndmin=1) * self.scale + self.offsets
        self.add_output("y", self.y.size)

    def output(self, t, x, d, u):
        return (self.y if self.enabled else np.zeros_like(self.y),)
