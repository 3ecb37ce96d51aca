"""User-facing errors: one clear line naming the file, block, port or parameter."""


class CosimError(Exception):
    """Base of every error caused by the user's input; the CLI prints it without a traceback."""


class DiagramError(CosimError):
    """A diagram file or a diagram built from Python is wrong (file, line, block, key)."""


class ParameterError(CosimError):
    """A block parameter has a wrong value, shape or unit."""


class UnitError(CosimError):
    """A unit string cannot be parsed or two units do not agree."""


class SimulationError(CosimError):
    """The simulation stopped early; `partial` holds the result recorded until then."""

    def __init__(self, message, partial=None):
        super().__init__(message)
        self.partial = partial


class SolverFailed(SimulationError):
    """The solver could not go on (a failed step, no progress); `calm`: nothing blew up,
    so another solver or step size may (cosim.retry)."""

    def __init__(self, message, partial=None, calm=True):
        super().__init__(message, partial)
        self.calm = calm


class BecameStiff(SolverFailed):
    """auto's explicit solver found the diagram stiff on the way (cosim.retry)."""


class Interrupted(SimulationError):
    """The user stopped the run (Ctrl-C); `partial` holds what was computed."""


def located(message, file=None, line=None, block=None, key=None):
    """Prefix a message with where it comes from: `file:line: block 'b', key 'k': message`."""
    where = ""
    if file:
        where = f"{file}:{line}: " if line else f"{file}: "
    if block:
        where += f"block '{block}'"
        where += f", key '{key}': " if key else ": "
    elif key:
        where += f"key '{key}': "
    return where + message


class Terminate(Exception):
    """A block ends the run normally (an FMU asking to terminate): not an error.

    The outputs already computed are those at time `at` (s); the block's own outputs
    are then those at `t` >= at, where the run ends."""

    def __init__(self, message, block, at, t):
        super().__init__(message)
        self.block, self.at, self.t = block, at, t
