"""Typed signals: type conversion, relational and logical blocks (Simulink's Data Type
Conversion, Relational Operator, Logical Operator); the typed sources are Constant and Step
with a `dtype` (blocks/sources.py).

Every value travels as a float64 number; a port's dtype ("float64", "float32", "int",
"int8".."uint64", "bool") says what it holds, and the diagram refuses a wire between
different dtypes.  Integers are whole numbers in the dtype's range, Booleans 0 or 1.
"""
import numpy as np

from cosim.block import Block, Param
from cosim.errors import ParameterError
from cosim_blocks.ccode import choice, fragment, real

DTYPES = ("float64", "float32", "int", "int8", "uint8", "int16", "uint16", "uint32", "int64",
          "uint64", "bool")
_RANGES = {"int": (-2**31, 2**31 - 1), "int8": (-2**7, 2**7 - 1), "uint8": (0, 2**8 - 1),
           "int16": (-2**15, 2**15 - 1), "uint16": (0, 2**16 - 1), "uint32": (0, 2**32 - 1),
           "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1), "bool": (0, 1)}
DTYPE = Param("float64", kind="choice", choices=DTYPES, doc="data type of the signal")
_ROUNDING = {"round": lambda v: np.where(v >= 0, np.floor(v + 0.5), np.ceil(v - 0.5)),
             "floor": np.floor, "ceil": np.ceil, "fix": np.trunc, "nearest_even": np.round}


def typed(values, dtype, where):
    """values as float64, checked to be representable in dtype; ParameterError names where."""
    v = np.atleast_1d(np.asarray(values, dtype=float))
    if dtype in _RANGES:
        lo, hi = _RANGES[dtype]
        if np.any(v != np.round(v)) or np.any(v < lo) or np.any(v > hi):
            what = "0 or 1 (false or true)" if dtype == "bool" else f"whole numbers in [{lo}, {hi}]"
            raise ParameterError(f"{where}: a {dtype} signal holds {what}, got {v.tolist()}")
    if dtype == "float32":
        v = v.astype(np.float32).astype(float)
    return v


class DataTypeConversion(Block):
    """y = u converted from `input_dtype` to `dtype`: to an integer by `rounding` (round:
    half away from zero, floor, ceil, fix: towards zero, nearest_even) and saturated to
    its range; to bool: u != 0; to float: the value (float32 rounds to single precision)."""
    params = {"dtype": Param("int", kind="choice", choices=DTYPES, doc="output data type"),
              "input_dtype": Param("float64", kind="choice", choices=DTYPES, doc="input data type"),
              "rounding": Param("round", kind="choice", choices=tuple(_ROUNDING),
                                doc="float to integer rounding"),
              "size": Param(1, kind="int", min=1, doc="number of elements")}

    def setup(self):
        self.add_input("u", self.size, dtype=self.input_dtype)
        self.add_output("y", self.size, dtype=self.dtype)

    def output(self, t, x, d, u):
        v = np.asarray(u[0], dtype=float)
        if self.dtype == "bool":
            return ((v != 0).astype(float),)
        if self.dtype in _RANGES:
            return (np.clip(_ROUNDING[self.rounding](v), *_RANGES[self.dtype]).astype(float),)
        if self.dtype == "float32":
            return (v.astype(np.float32).astype(float),)
        return (v.copy(),)

    def c_code(self):
        return fragment("conversion", "logic.c", dims=(self.size,), integer_parameters=(
            choice(self, "dtype", {k: i for i, k in enumerate(DTYPES)}),
            choice(self, "rounding", {k: i for i, k in enumerate(_ROUNDING)})))


_COMPARE = {"<": np.less, "<=": np.less_equal, "==": np.equal, "!=": np.not_equal,
            ">=": np.greater_equal, ">": np.greater}


class Compare(Block):
    """y = u1 <op> u2 (bool) elementwise; with one input (`threshold` given) u <op> threshold.
    Its zero crossings u1 - u2 stop the integration where the result may change."""
    params = {"op": Param("<", kind="choice", choices=tuple(_COMPARE), doc="relation"),
              "threshold": Param(None, kind="any", doc="compare u with this constant (none: "
                                                       "a second input u2)"),
              "dtype": DTYPE, "size": Param(1, kind="int", min=1, doc="number of elements")}

    def setup(self):
        self.add_input("u1" if self.threshold is None else "u", self.size, dtype=self.dtype)
        if self.threshold is None:
            self.add_input("u2", self.size, dtype=self.dtype)
        else:
            self.c = np.broadcast_to(typed(self.threshold, self.dtype, f"block '{self.name}' "
                                           f"(Compare), parameter 'threshold'"), (self.size,))
        self.add_output("y", self.size, dtype="bool")
        self.n_zero_crossings = self.size

    def _operands(self, u):
        return (u[0], u[1]) if self.threshold is None else (u[0], self.c)

    def output(self, t, x, d, u):
        a, b = self._operands(u)
        return (_COMPARE[self.op](a, b).astype(float),)

    def zero_crossings(self, t, x, d, u):
        a, b = self._operands(u)
        return np.asarray(a, dtype=float) - b

    def c_code(self):
        threshold = () if self.threshold is None else (real(self, "threshold", self.c),)
        return fragment("compare", "logic.c", "zero_crossings", dims=(self.size, int(bool(threshold))),
                        real_parameters=threshold, n_zero_crossings=self.size,
                        integer_parameters=(choice(self, "op", {k: i for i, k in enumerate(_COMPARE)}),))


class Logic(Block):
    """y = and/or/xor of the inputs u1..un (bool), or not u1 (one input)."""
    params = {"op": Param("and", kind="choice", choices=("and", "or", "xor", "not"),
                          doc="logical operation"),
              "n": Param(2, kind="int", min=1, doc="number of inputs (1 for not)"),
              "size": Param(1, kind="int", min=1, doc="number of elements")}

    def setup(self):
        n = 1 if self.op == "not" else self.n
        if self.op != "not" and n < 2:
            raise ParameterError(f"block '{self.name}' (Logic), parameter 'n': '{self.op}' "
                                 f"needs at least 2 inputs, got {n}")
        for k in range(n):
            self.add_input(f"u{k + 1}", self.size, dtype="bool")
        self.add_output("y", self.size, dtype="bool")

    def output(self, t, x, d, u):
        b = [np.asarray(v) != 0 for v in u]
        if self.op == "not":
            y = ~b[0]
        else:
            fn = {"and": np.logical_and, "or": np.logical_or, "xor": np.logical_xor}[self.op]
            y = fn.reduce(b)
        return (y.astype(float),)

    def c_code(self):
        return fragment("logic", "logic.c", dims=(self.size, len(self.inputs)), integer_parameters=(
            choice(self, "op", {k: i for i, k in enumerate(("and", "or", "xor", "not"))}),))
