"""The compiled path of a Model-Exchange FMU block: kernels that the fused program
(cosim.fused) calls like any block's, which call the FMU's own C functions through their
addresses (setTime, setContinuousStates, set/get of each variable type, getDerivatives /
getContinuousStateDerivatives, getEventIndicators, getDirectionalDerivative): no Python,
no fmpy wrapper and no allocation per evaluation.

A block's kernels share one int64 array, its cell (below), whose address is the kernel's
only parameter: the instance and function addresses there change with each run, the
parameter does not. The cell holds the two paths' "already set" flags (the fmpy path,
which the event handling still takes, and the compiled one each invalidate the other's)
and the first failed call's status, which `CompiledME.check` turns into the FMUError of
the fmpy path after each pass of the program. The FMU's log callback is the one it was
instantiated with (cosim.fmi.block), so its messages reach the same logger.

Inputs and outputs travel in groups of one FMI type each (a table of int64 rows, GROUP_*):
the flat float64 values are converted as the fmpy path does (rounded to integers, nonzero
is true). Continuous-time mode sets only the continuous Real inputs; initialization mode
sets every input. Eligible: Model Exchange whose ports are of the types in _CODES; any
other FMU block keeps the fmpy path, and `reason` says why.
"""
import ctypes
import zipfile
from xml.etree import ElementTree

import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from cosim.block import Kernel
from cosim.pointers import float_pointer, int_pointer

from . import variables as fmivars

# the cell: int64 slots
(COMPONENT, SET_TIME, SET_STATES, GET_DERIVATIVES, GET_DIRECTIONAL, GET_INDICATORS, FMI, MODE,
 STATUS, FAILED, KERNEL_SET, PYTHON_SET, INPUTS, N_INPUT_GROUPS, OUTPUTS, N_OUTPUT_GROUPS,
 CONT_INDEX, N_CONT, SCRATCH, LAST, N_STATES, VR_UNKNOWN, N_UNKNOWN, VR_KNOWN, KNOWN_INDEX,
 N_KNOWN, CELL_SIZE) = range(27)
STOPPED, INITIALIZING, CONTINUOUS = 0, 1, 2            # MODE
# FAILED: these calls, or 100 + an input group (its set), 200 + an output group (its get)
CALLS = ("setTime", "setContinuousStates", "getDerivatives", "getDirectionalDerivative",
         "getEventIndicators", "the compiled kernel (called out of continuous-time mode)")
# a group row: its type code, set/get function, value references (uint32) and their number,
# positions in the flat vector (int64) and their number, typed buffer, continuous (0/1)
(GROUP_CODE, GROUP_FN, GROUP_VR, GROUP_N_VR, GROUP_INDEX, GROUP_N, GROUP_BUFFER,
 GROUP_CONTINUOUS, GROUP_WIDTH) = range(9)
F64, F32, I32, I64, B32, B8 = range(6)
_CODES = {2: {"Real": (F64, "Real"), "Integer": (I32, "Integer"), "Enumeration": (I32, "Integer"),
              "Boolean": (B32, "Boolean")},
          3: {"Float64": (F64, "Float64"), "Float32": (F32, "Float32"), "Int32": (I32, "Int32"),
              "Int64": (I64, "Int64"), "Enumeration": (I64, "Int64"),
              "Boolean": (B8, "Boolean")}}
_BUFFER_DTYPES = {F64: np.float64, F32: np.float32, I32: np.int32, I64: np.int64, B32: np.int32,
                  B8: np.uint8}
_ERROR = 2            # statuses above warning fail (discard, error, fatal), as in fmpy


@intrinsic
def ccall(typingctx, fn, args):
    """Call the C function at address fn with args (a tuple: int64 values and addresses,
    float64 values); returns its int (an FMI status) as int64. Addresses and size_t pass
    as 64-bit integers (the same registers as pointers on x86-64 and AArch64)."""
    if not isinstance(args, types.BaseTuple):
        return None

    def codegen(context, builder, signature, cargs):
        values = cgutils.unpack_tuple(builder, cargs[1], len(args))
        params = [ir.DoubleType() if a == types.float64 else ir.IntType(64) for a in args]
        fnty = ir.FunctionType(ir.IntType(32), params)
        status = builder.call(builder.inttoptr(cargs[0], fnty.as_pointer()), values)
        return builder.sext(status, ir.IntType(64))
    return types.int64(fn, args), codegen


def _typed_pointer(numba_type):
    def typer(typingctx, addr):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
        return types.CPointer(numba_type)(addr), codegen
    return typer


float32_pointer = intrinsic(_typed_pointer(types.float32))
int32_pointer = intrinsic(_typed_pointer(types.int32))
uint8_pointer = intrinsic(_typed_pointer(types.uint8))


@njit(cache=True)
def _cell(p):
    return carray(int_pointer(np.int64(p[0])), CELL_SIZE)


@njit(cache=True)
def _failed(cell, status, call):
    if status >= _ERROR and cell[STATUS] < _ERROR:
        cell[STATUS], cell[FAILED] = status, call
    return status >= _ERROR


@njit(cache=True)
def _transfer(cell, g, flat, setting):
    """Set (from flat) or get (into flat) the values of group row g (a view of the table)."""
    code, n, buf = g[GROUP_CODE], g[GROUP_N], g[GROUP_BUFFER]
    index = carray(int_pointer(g[GROUP_INDEX]), n)
    if setting:
        for i in range(n):
            v = flat[index[i]]
            if code == F64:
                float_pointer(buf)[i] = v
            elif code == F32:
                float32_pointer(buf)[i] = np.float32(v)
            elif code == I32:
                int32_pointer(buf)[i] = np.int32(np.rint(v))
            elif code == I64:
                int_pointer(buf)[i] = np.int64(np.rint(v))
            elif code == B32:
                int32_pointer(buf)[i] = 1 if v != 0.0 else 0
            else:
                uint8_pointer(buf)[i] = 1 if v != 0.0 else 0
    if cell[FMI] == 2:
        s = ccall(g[GROUP_FN], (cell[COMPONENT], g[GROUP_VR], g[GROUP_N_VR], buf))
    else:
        s = ccall(g[GROUP_FN], (cell[COMPONENT], g[GROUP_VR], g[GROUP_N_VR], buf, n))
    if not setting and s < _ERROR:
        for i in range(n):
            if code == F64:
                v = float_pointer(buf)[i]
            elif code == F32:
                v = np.float64(float32_pointer(buf)[i])
            elif code == I32 or code == B32:
                v = np.float64(int32_pointer(buf)[i])
            elif code == I64:
                v = np.float64(int_pointer(buf)[i])
            else:
                v = 1.0 if uint8_pointer(buf)[i] != 0 else 0.0
            flat[index[i]] = v
    return s


@njit(cache=True)
def _set_inputs(cell, u, continuous_only):
    groups = carray(int_pointer(cell[INPUTS]), (cell[N_INPUT_GROUPS], GROUP_WIDTH))
    for k in range(groups.shape[0]):
        if continuous_only and groups[k, GROUP_CONTINUOUS] == 0:
            continue
        if _failed(cell, _transfer(cell, groups[k], u, True), 100 + k):
            return False
    return True


@njit(cache=True)
def _prepare(t, x, u, cell):
    """Give the FMU time, states and continuous inputs (skipped when the last call set the
    same); in initialization mode every input and nothing else. False after a failed call."""
    if cell[STATUS] >= _ERROR:
        return False
    mode = cell[MODE]
    if mode == INITIALIZING:
        cell[PYTHON_SET] = 0
        return _set_inputs(cell, u, False)
    if mode != CONTINUOUS:
        _failed(cell, 3, 5)
        return False
    nx = cell[N_STATES]
    last = carray(float_pointer(cell[LAST]), 1 + nx + u.size)
    if cell[KERNEL_SET] != 0 and last[0] == t:
        same = True
        for i in range(nx):
            if last[1 + i] != x[i]:
                same = False
                break
        if same:
            for i in range(u.size):
                if last[1 + nx + i] != u[i]:
                    same = False
                    break
        if same:
            return True
    cell[PYTHON_SET] = 0
    cell[KERNEL_SET] = 0
    if _failed(cell, ccall(cell[SET_TIME], (cell[COMPONENT], t)), 0):
        return False
    if nx and _failed(cell, ccall(cell[SET_STATES], (cell[COMPONENT], x.ctypes.data, nx)), 1):
        return False
    if not _set_inputs(cell, u, True):
        return False
    last[0] = t
    for i in range(nx):
        last[1 + i] = x[i]
    for i in range(u.size):
        last[1 + nx + i] = u[i]
    cell[KERNEL_SET] = 1
    return True


@njit(cache=True)
def _nan(out):
    for i in range(out.size):
        out[i] = np.nan


@njit(cache=True)
def me_output(t, x, d, u, p, y):
    """The FMU's outputs at (t, x, u) into y (NaN after a failed call)."""
    cell = _cell(p)
    if not _prepare(t, x, u, cell):
        _nan(y)
        return
    groups = carray(int_pointer(cell[OUTPUTS]), (cell[N_OUTPUT_GROUPS], GROUP_WIDTH))
    for k in range(groups.shape[0]):
        if _failed(cell, _transfer(cell, groups[k], y, False), 200 + k):
            _nan(y)
            return


@njit(cache=True)
def me_derivative(t, x, d, u, p, dx):
    """The FMU's state derivatives at (t, x, u) into dx (NaN after a failed call)."""
    cell = _cell(p)
    if cell[MODE] != CONTINUOUS:
        _failed(cell, 3, 5)
        _nan(dx)
    elif not _prepare(t, x, u, cell) or _failed(
            cell, ccall(cell[GET_DERIVATIVES], (cell[COMPONENT], dx.ctypes.data, dx.size)), 2):
        _nan(dx)


@njit(cache=True)
def me_event_indicators(t, x, u, p, z):
    """The FMU's event indicators at (t, x, u) into z (NaN after a failed call)."""
    cell = _cell(p)
    if cell[MODE] != CONTINUOUS:
        _failed(cell, 3, 5)
        _nan(z)
    elif not _prepare(t, x, u, cell) or (z.size > 0 and _failed(
            cell, ccall(cell[GET_INDICATORS], (cell[COMPONENT], z.ctypes.data, z.size)), 4)):
        _nan(z)


@njit(cache=True)
def me_jacobian(t, x, d, u, p, A):
    """A = d[outputs; derivatives]/d[states, inputs] (C order) from the FMU's directional
    derivatives, one column per call (the program zeroed A: discrete inputs stay 0)."""
    cell = _cell(p)
    rows = A.shape[0]
    if cell[MODE] != CONTINUOUS:
        _failed(cell, 3, 5)
    if cell[MODE] != CONTINUOUS or not _prepare(t, x, u, cell):
        A[:, :] = np.nan
        return
    known = carray(int_pointer(cell[KNOWN_INDEX]), cell[N_KNOWN])
    scratch = carray(float_pointer(cell[SCRATCH]), rows + 1)
    scratch[rows] = 1.0                                       # the seed
    seed, out = scratch[rows:].ctypes.data, scratch.ctypes.data
    for k in range(known.size):
        vr = cell[VR_KNOWN] + 4 * k
        if cell[FMI] == 2:
            s = ccall(cell[GET_DIRECTIONAL], (cell[COMPONENT], cell[VR_UNKNOWN], cell[N_UNKNOWN],
                                              vr, 1, seed, out))
        else:
            s = ccall(cell[GET_DIRECTIONAL], (cell[COMPONENT], cell[VR_UNKNOWN], cell[N_UNKNOWN],
                                              vr, 1, seed, 1, out, rows))
        if _failed(cell, s, 3):
            A[:, :] = np.nan
            return
        for i in range(rows):
            A[i, known[k]] = scratch[i]


KERNELS = ((me_output, False), (me_derivative, False), (me_jacobian, True))   # (fn, matrix)


def compile_indicators():
    """Compile me_event_indicators for the arrays a run passes it (cosim precompile): on a
    cell out of continuous-time mode, which calls nothing."""
    cell = np.zeros(CELL_SIZE, dtype=np.int64)
    me_event_indicators(0.0, np.zeros(1), np.zeros(1), np.array([float(cell.ctypes.data)]),
                        np.zeros(1))


class CompiledME:
    """The compiled kernels of one Model-Exchange FMU block and the cell they share."""

    def __init__(self, block):
        self.block = block
        in_vars = [v for s in block.input_specs for v in s.variables]
        out_vars = [v for s in block.output_specs for v in s.variables]
        nu, nx = sum(fmivars.size_of(v) for v in in_vars), block.nx
        ny = sum(fmivars.size_of(v) for v in out_vars)
        self._keep = []                        # the arrays the cell points into
        self.inputs = self._groups(in_vars, by_continuity=True)
        self.outputs = self._groups(out_vars, by_continuity=False)
        c = self.cell = np.zeros(CELL_SIZE, dtype=np.int64)
        c[FMI], c[N_STATES] = block.fmi, nx
        c[INPUTS], c[N_INPUT_GROUPS] = self._address(self.inputs.table), len(self.inputs.names)
        c[OUTPUTS], c[N_OUTPUT_GROUPS] = self._address(self.outputs.table), len(self.outputs.names)
        c[LAST] = self._address(np.zeros(1 + nx + nu))
        c[SCRATCH] = self._address(np.zeros(ny + nx + 1))
        self.directional = _directional(block, in_vars, out_vars)
        if self.directional is not None:
            unknown, known_vr, known_index = self.directional
            c[VR_UNKNOWN], c[N_UNKNOWN] = self._address(unknown), unknown.size
            c[VR_KNOWN] = self._address(known_vr)
            c[KNOWN_INDEX], c[N_KNOWN] = self._address(known_index), known_index.size
        self.params = np.array([float(c.ctypes.data)])

    def _address(self, array):
        self._keep.append(array)
        return array.ctypes.data

    def _groups(self, variables, by_continuity):
        """The group table of these variables: one group per type (and, for inputs, per
        continuous or discrete), value references in order."""
        fmi, groups, pos = self.block.fmi, {}, 0
        for v in variables:
            code, accessor = _CODES[fmi][v.type]
            cont = int(by_continuity and not fmivars.is_discrete(v))
            vrs, index = groups.setdefault((code, accessor, cont), ([], []))
            vrs.append(v.valueReference)
            index.extend(range(pos, pos + fmivars.size_of(v)))
            pos += fmivars.size_of(v)
        table = np.zeros((len(groups), GROUP_WIDTH), dtype=np.int64)
        for row, ((code, accessor, cont), (vrs, index)) in zip(table, groups.items()):
            row[GROUP_CODE], row[GROUP_CONTINUOUS] = code, cont
            row[GROUP_VR], row[GROUP_N_VR] = self._address(np.array(vrs, dtype=np.uint32)), len(vrs)
            row[GROUP_INDEX] = self._address(np.array(index, dtype=np.int64))
            row[GROUP_N] = len(index)
            row[GROUP_BUFFER] = self._address(np.zeros(len(index), dtype=_BUFFER_DTYPES[code]))
        return _Groups(table, [accessor for _, accessor, _ in groups])

    def kernel(self):
        return Kernel(output=me_output, derivative=me_derivative, params=self.params,
                      jacobian=me_jacobian if self.directional is not None else None,
                      check=self.check)

    def bind(self, fmu):
        """Point the cell at a new instance (fmpy's FMU2Model / FMU3Model): in initialization."""
        prefix = f"fmi{self.block.fmi}"
        functions = fmu._functions

        def address(name):
            fn = functions.get(prefix + name)
            return ctypes.cast(fn, ctypes.c_void_p).value if fn is not None else 0
        c = self.cell
        c[SET_TIME], c[SET_STATES] = address("SetTime"), address("SetContinuousStates")
        c[GET_DERIVATIVES] = address("GetDerivatives" if self.block.fmi == 2
                                     else "GetContinuousStateDerivatives")
        c[GET_INDICATORS] = address("GetEventIndicators")
        c[GET_DIRECTIONAL] = address("GetDirectionalDerivative")
        for groups, verb in ((self.inputs, "Set"), (self.outputs, "Get")):
            for row, accessor in zip(groups.table, groups.names):
                row[GROUP_FN] = address(verb + accessor)
        c[COMPONENT] = fmu.component or 0
        c[STATUS] = c[FAILED] = 0
        self.mode(INITIALIZING)

    def mode(self, mode):
        """The FMU's mode as the kernels must know it; forgets what either path last set."""
        c = self.cell
        c[MODE], c[KERNEL_SET], c[PYTHON_SET] = mode, 0, 0

    def event_indicators(self, t, x, u, z):
        """The event indicators into z (x, u: C-contiguous float64), from compiled code."""
        me_event_indicators(t, x, u, self.params, z)
        self.check()

    def python_set(self):
        """Whether the fmpy path's last set values are still the FMU's."""
        return self.cell[PYTHON_SET] != 0

    def set_by_python(self):
        """The fmpy path set time, states and inputs: the kernels' last ones are stale."""
        self.cell[PYTHON_SET], self.cell[KERNEL_SET] = 1, 0

    def check(self):
        """Raise the fmpy path's FMUError for the first failed call of the kernels."""
        c = self.cell
        if c[STATUS]:
            status, call = int(c[STATUS]), int(c[FAILED])
            c[STATUS] = 0
            self.mode(STOPPED)
            if call >= 200:
                name = "get" + self.outputs.names[call - 200]
            elif call >= 100:
                name = "set" + self.inputs.names[call - 100]
            else:
                name = CALLS[call]
            self.block._compiled_failed(name, status)


class _Groups:
    def __init__(self, table, names):
        self.table, self.names = table, names


def reason(block):
    """Why the Model-Exchange block cannot take the compiled path ('' when it can)."""
    for spec in block.input_specs + block.output_specs:
        for v in spec.variables:
            if v.type not in _CODES[block.fmi]:
                return f"variable '{v.name}' is of type {v.type}"
    return ""


def _fmi3_provides_directional(path):
    """FMI 3's ModelExchange providesDirectionalDerivatives (fmpy reads only FMI 2's name)."""
    with zipfile.ZipFile(path) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    me = root.find("ModelExchange")
    return me is not None and me.get("providesDirectionalDerivatives") in ("true", "1")


def _refs(variables):
    return np.array([v.valueReference for v in variables], dtype=np.uint32)


def _directional(block, in_vars, out_vars):
    """(unknown refs [outputs, derivatives], known refs [states, continuous inputs], their
    columns in A) when the FMU provides directional derivatives and every port is a
    Float64 scalar, else None."""
    md = block.md
    provides = (md.modelExchange.providesDirectionalDerivative if block.fmi == 2
                else _fmi3_provides_directional(block.path))
    if not provides or any(fmivars.size_of(v) != 1 or _CODES[block.fmi][v.type][0] != F64
                           for v in in_vars + out_vars):
        return None
    derivatives = [u.variable for u in md.derivatives]
    states = [v.derivative for v in derivatives]
    if any(s is None for s in states) or len(states) != block.nx:
        return None
    known = list(enumerate(states))
    known += [(block.nx + j, v) for j, v in enumerate(in_vars) if not fmivars.is_discrete(v)]
    return (_refs(out_vars + derivatives), _refs([v for _, v in known]),
            np.array([j for j, _ in known], dtype=np.int64))
