"""The compiled path of a Co-Simulation FMU block: set inputs, doStep, get outputs through
the FMU's own C functions (addresses from fmpy's loaded library), from compiled code: no
fmpy wrapper, no Python and no allocation per communication step.

The cell is cosim.fmi.kernel's (its typed input and output groups, component, status
slots) with the doStep slots after it; `step` is called from Python (FMU.update,
FMU.do_step) or from the compiled hit loop (cosim.fmi.hits). A step that does not end
well (a failed set or get, doStep's discard, error or fatal, FMI 3's terminateSimulation)
returns a nonzero code with the cell saying which call, and `CompiledCS.finish` does what
the fmpy path does then (the same FMUError, Terminate's end time) through fmpy on the same
instance. The log callback is the instance's own (cosim.fmi.block), so the FMU's messages
reach the same logger.
"""
import ctypes

import numpy as np
from numba import carray, njit

from cosim.pointers import float_pointer, int_pointer

from . import kernel as mk
from .errors import FMUError

# the cell: kernel.py's slots, then doStep's function, its FMI 3 out-arguments (three
# fmi3Boolean bytes, lastSuccessfulTime), noSetFMUStatePriorToCurrentPoint, the state's set
# (fmi2SetFMUstate / fmi3SetFMUState), and FMI 2's setRealInputDerivatives with the row of
# the Real input group (-1: none), the orders (int32 ones) and a float64 buffer
(DO_STEP, FLAGS, LAST_TIME, NO_SET_PRIOR, SET_STATE, SET_DERIVATIVES, DERIVATIVE_GROUP, ORDERS,
 DERIVATIVES, CELL_SIZE) = range(mk.CELL_SIZE, mk.CELL_SIZE + 10)
OK, FAILED, TERMINATE = 0, 1, 2                      # step's codes
# FAILED slot: doStep, setRealInputDerivatives, setFMUstate (100 + k, 200 + k: groups)
STEP_CALL, DERIVATIVES_CALL, STATE_CALL = 300, 400, 500


@njit(cache=True)
def step(cell, t, h, u, y):
    """Inputs u, doStep(t, h), outputs into y; OK, FAILED (the cell's FAILED and STATUS
    slots say which call and its status) or TERMINATE (FMI 3 asked to end; y not read)."""
    cell[mk.STATUS] = 0
    cell[mk.FAILED] = 0
    if not mk._set_inputs(cell, u, False):
        return FAILED
    return _step_outputs(cell, t, h, y)


@njit(cache=True)
def ramp_step(cell, t, h, u, du, y):
    """step with the Real inputs' first derivatives du (1/s, positions as in u) set after
    the inputs (FMI 2 setRealInputDerivatives)."""
    cell[mk.STATUS] = 0
    cell[mk.FAILED] = 0
    if not mk._set_inputs(cell, u, False):
        return FAILED
    k = cell[DERIVATIVE_GROUP]
    if k >= 0:
        g = carray(int_pointer(cell[mk.INPUTS]), (cell[mk.N_INPUT_GROUPS], mk.GROUP_WIDTH))[k]
        index, buf = carray(int_pointer(g[mk.GROUP_INDEX]), g[mk.GROUP_N]), cell[DERIVATIVES]
        for i in range(index.size):
            float_pointer(buf)[i] = du[index[i]]
        s = mk.ccall(cell[SET_DERIVATIVES], (cell[mk.COMPONENT], g[mk.GROUP_VR],
                                             g[mk.GROUP_N_VR], cell[ORDERS], buf))
        if mk._failed(cell, s, DERIVATIVES_CALL):
            return FAILED
    return _step_outputs(cell, t, h, y)


@njit(cache=True)
def read(cell, u, y):
    """Inputs u at the current communication point, then the outputs into y: OK or FAILED."""
    cell[mk.STATUS] = 0
    cell[mk.FAILED] = 0
    if not mk._set_inputs(cell, u, False):
        return FAILED
    return _outputs(cell, y)


@njit(cache=True)
def set_state(cell, state):
    """The FMU state at address `state` back (get/set FMU state): OK or FAILED."""
    cell[mk.STATUS] = 0
    cell[mk.FAILED] = 0
    s = mk.ccall(cell[SET_STATE], (cell[mk.COMPONENT], state))
    return FAILED if mk._failed(cell, s, STATE_CALL) else OK


@njit(cache=True)
def _outputs(cell, y):
    groups = carray(int_pointer(cell[mk.OUTPUTS]), (cell[mk.N_OUTPUT_GROUPS], mk.GROUP_WIDTH))
    for k in range(groups.shape[0]):
        if mk._failed(cell, mk._transfer(cell, groups[k], y, False), 200 + k):
            return FAILED
    return OK


@njit(cache=True)
def _step_outputs(cell, t, h, y):
    """doStep(t, h) (the inputs set), then the outputs into y."""
    if cell[mk.FMI] == 2:
        s = mk.ccall(cell[DO_STEP], (cell[mk.COMPONENT], t, h, cell[NO_SET_PRIOR]))
    else:
        flags = cell[FLAGS]
        s = mk.ccall(cell[DO_STEP], (cell[mk.COMPONENT], t, h, cell[NO_SET_PRIOR], flags,
                                     flags + 1, flags + 2, cell[LAST_TIME]))
    if s >= mk._ERROR:
        cell[mk.STATUS], cell[mk.FAILED] = s, STEP_CALL
        return FAILED
    if cell[mk.FMI] == 3 and mk.uint8_pointer(cell[FLAGS])[1] != 0:
        return TERMINATE
    return _outputs(cell, y)


class _StatusError(Exception):
    """A call's status as fmpy's exception carries it (for fmi.instance.Instance.call)."""

    def __init__(self, status):
        super().__init__(f"status {status}")
        self.status = status


def _raise(exc):
    raise exc


class CompiledCS:
    """The compiled step of one Co-Simulation FMU block and its cell; y: the outputs of the
    last step."""

    def __init__(self, block):
        self.block, self._keep = block, []         # _keep: the arrays the cell points into
        in_vars = [v for s in block.input_specs for v in s.variables]
        out_vars = [v for s in block.output_specs for v in s.variables]
        self.inputs = mk.CompiledME._groups(self, in_vars, by_continuity=False)
        self.outputs = mk.CompiledME._groups(self, out_vars, by_continuity=False)
        self.flags, self.last_time = np.zeros(8, dtype=np.uint8), np.zeros(1)
        c = self.cell = np.zeros(CELL_SIZE, dtype=np.int64)
        c[mk.FMI] = block.fmi
        c[mk.INPUTS], c[mk.N_INPUT_GROUPS] = self._address(self.inputs.table), len(self.inputs.names)
        c[mk.OUTPUTS], c[mk.N_OUTPUT_GROUPS] = (self._address(self.outputs.table),
                                                len(self.outputs.names))
        c[FLAGS], c[LAST_TIME] = self._address(self.flags), self._address(self.last_time)
        real = [k for k, row in enumerate(self.inputs.table) if row[mk.GROUP_CODE] == mk.F64]
        c[DERIVATIVE_GROUP] = real[0] if real and block.fmi == 2 else -1
        n = int(self.inputs.table[real[0], mk.GROUP_N]) if real else 0
        c[ORDERS] = self._address(np.ones(n, dtype=np.int32))
        c[DERIVATIVES] = self._address(np.zeros(n))
        self.y = np.zeros(int(sum(self.outputs.table[:, mk.GROUP_N])))

    _address = mk.CompiledME._address

    def bind(self, fmu):
        """Point the cell at a new instance (fmpy's FMU2Slave / FMU3Slave)."""
        prefix, functions = f"fmi{self.block.fmi}", fmu._functions

        def address(name):
            fn = functions.get(prefix + name)
            return ctypes.cast(fn, ctypes.c_void_p).value if fn is not None else 0
        c = self.cell
        c[DO_STEP] = address("DoStep")
        c[SET_STATE] = address("SetFMUstate" if self.block.fmi == 2 else "SetFMUState")
        c[SET_DERIVATIVES] = address("SetRealInputDerivatives") if self.block.fmi == 2 else 0
        for groups, verb in ((self.inputs, "Set"), (self.outputs, "Get")):
            for row, accessor in zip(groups.table, groups.names):
                row[mk.GROUP_FN] = address(verb + accessor)
        c[mk.COMPONENT] = fmu.component or 0
        c[mk.STATUS] = c[mk.FAILED] = 0

    def run_step(self, inst, t, h, u, master=False, du=None):
        """One communication step (u: the flat float64 inputs, C-contiguous; du: their first
        derivatives, FMI 2 only): the outputs at t + h into y, or what the fmpy path raises;
        returns None, or the end time the FMU asked for (FMI 2 discard + terminated, FMI 3
        terminateSimulation; y read then). master: the master may set the state back
        (noSetFMUStatePriorToCurrentPoint false), and a request to end is an FMUError, as on
        FMU.do_step's fmpy path."""
        self.cell[NO_SET_PRIOR] = 0 if master else 1
        code = (step(self.cell, float(t), float(h), u, self.y) if du is None else
                ramp_step(self.cell, float(t), float(h), u, du, self.y))
        return None if code == OK else self.finish(inst, t, h, code, master)

    def finish(self, inst, t, h, code, master=False):
        """After a step that did not end well: the fmpy path's FMUError, or the end time
        the FMU asked for (its outputs read into y through fmpy)."""
        c, block = self.cell, self.block
        call, status = int(c[mk.FAILED]), int(c[mk.STATUS])
        what = f"doStep(t = {t:.6g} s, h = {h:.6g} s)"
        if code == FAILED and call != STEP_CALL:
            name = {DERIVATIVES_CALL: "setRealInputDerivatives", STATE_CALL: "setFMUstate"}.get(
                call) or ("get" + self.outputs.names[call - 200] if call >= 200
                          else "set" + self.inputs.names[call - 100])
            inst.call(name, _raise, _StatusError(status))
        if code == TERMINATE:
            if master:
                raise FMUError(f"{block.where}: the FMU asked to end the simulation at "
                               f"t = {t + h:.6g} s")
            end = float(self.last_time[0]) if self.flags[2] else t + h
        elif block.fmi == 2 and status == 2 and not master:              # fmi2Discard
            from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
            if not inst.call("getBooleanStatus", inst.fmu.getBooleanStatus, fmi2Terminated):
                inst.failed = "error"
                raise FMUError(f"{block.where}: {what} was discarded and the FMU did not ask "
                               f"to terminate (cosim does not repeat a step)"
                               f"{inst._last_message()}")
            end = inst.call("getRealStatus", inst.fmu.getRealStatus, fmi2LastSuccessfulTime)
        else:
            inst.call(what, _raise, _StatusError(status))
        self.y[:] = block._outputs.get(inst)
        return end


def reason(block):
    """Why the Co-Simulation block cannot take the compiled path ('' when it can)."""
    if not block.compiled:
        return "parameter compiled = false"
    for spec in block.input_specs + block.output_specs:
        for v in spec.variables:
            if v.type not in mk._CODES[block.fmi]:
                return f"variable '{v.name}' is of type {v.type}"
    return ""
