"""From an FMU's model description to block ports and checked start values.

Inputs and outputs (causality input/output) of type Real/Float64, Float32,
Integer/Int*/UInt*/Enumeration and Boolean become ports.  Scalars with structured
names `tau[1]`..`tau[n]` (1-based) form one vector port `tau` of size n, elements in
index order; an FMI 3 array variable (`<Dimension>`) is one port of all its elements
(row-major); other names become port names with every character that is not a letter,
digit or `_` replaced by `_` (`body.v` -> `body_v`).  Every value travels as a float64
number but the port declares its dtype: "float64", "float32", "int" (Integer, Int32,
Enumeration), "int8".."uint64" (the other FMI 3 integers) or "bool".
"""
import math
import re

import numpy as np
from dataclasses import dataclass, field

from cosim import expr, units
from cosim.errors import UnitError

from .errors import FMUError

_ELEMENT = re.compile(r"^(.+)\[(\d+)\]$")
_DTYPES = {"Real": "float64", "Float64": "float64", "Float32": "float32", "Integer": "int",
           "Enumeration": "int", "Int32": "int", "Int8": "int8", "UInt8": "uint8",
           "Int16": "int16", "UInt16": "uint16", "UInt32": "uint32", "Int64": "int64",
           "UInt64": "uint64", "Boolean": "bool"}


def dtype_of(fmi_type):
    """The port dtype of an FMI variable type ('float64', 'int', 'bool', ...), None if none
    fits (String, Binary, Clock)."""
    return _DTYPES.get(fmi_type)


def _kind(dtype):
    return None if dtype is None else ("float64" if dtype.startswith("float") else
                                       "bool" if dtype == "bool" else "int")


def size_of(v):
    """Number of elements of a variable: 1, or the product of an FMI 3 array's dimensions."""
    return int(math.prod(v.shape)) if v.dimensions else 1


def is_discrete(v):
    """True for a variable of discrete variability (every Integer, Boolean, Enumeration):
    as an input, it is set only in initialization and event mode."""
    return v.variability != "continuous" or _kind(dtype_of(v.type)) != "float64"


def unit_of(variable):
    """The variable's unit: its own, else its declared type's; None when it has none."""
    unit = variable.unit
    if not unit and variable.declaredType is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or None


@dataclass
class PortSpec:
    """One block port made of FMU scalar variables (in element order)."""
    name: str
    dtype: str
    unit: str | None
    variables: list = field(default_factory=list)
    description: str = ""

    @property
    def size(self):
        return sum(size_of(v) for v in self.variables)


def port_name(text):
    """A valid port name for an FMU (base) variable name."""
    name = re.sub(r"\W", "_", text, flags=re.ASCII)
    return "_" + name if name[:1].isdigit() else name


def ports(md, causality, where):
    """The PortSpecs of every variable with this causality, in order of first appearance."""
    groups = {}           # port name -> (spec, {index: variable} or None for a scalar)
    for v in md.modelVariables:
        if v.causality != causality:
            continue
        dtype = dtype_of(v.type)
        if dtype is None:
            continue                         # String, Binary, Clock: not a signal
        if v.dimensions and any(d.variable is not None for d in v.dimensions):
            raise FMUError(f"{where}: {causality} '{v.name}' is an FMI 3 array sized by a "
                           f"structural parameter, not supported (fixed <Dimension start> is)")
        match = None if v.dimensions else _ELEMENT.match(v.name)
        base, index = (match.group(1), int(match.group(2))) if match else (v.name, None)
        name = port_name(base)
        unit = unit_of(v)
        if name not in groups:
            groups[name] = (PortSpec(name, dtype, unit, description=v.description or ""),
                            {} if index is not None else None)
            if index is None:
                groups[name][0].variables.append(v)
                continue
        spec, elements = groups[name]
        if elements is None or index is None:
            raise FMUError(f"{where}: {causality} '{v.name}' clashes with another {causality} "
                           f"that also becomes port '{name}'")
        if index in elements:
            raise FMUError(f"{where}: {causality} '{v.name}' appears twice")
        if dtype != spec.dtype or unit != spec.unit:
            raise FMUError(f"{where}: elements of {causality} '{base}' differ in type or unit "
                           f"('{v.name}' is {v.type} in {unit!r})")
        elements[index] = v
    result = []
    for spec, elements in groups.values():
        if elements is not None:
            missing = sorted(set(range(1, max(elements) + 1)) - set(elements))
            if missing:
                raise FMUError(f"{where}: {causality} vector '{spec.name}' has no element "
                               f"[{missing[0]}] (elements are numbered from 1)")
            spec.variables = [elements[i] for i in sorted(elements)]
        result.append(spec)
    return result


def feedthrough(md, output, inputs):
    """Names of the input ports that the output port depends on directly.

    From the ModelStructure's output dependencies; an output without dependency
    information depends on every input."""
    deps = {u.variable.name: u.dependencies for u in md.outputs if u.variable is not None}
    input_port = {v.name: spec.name for spec in inputs for v in spec.variables}
    needed = set()
    for v in output.variables:
        listed = deps.get(v.name)
        if listed is None:
            return tuple(spec.name for spec in inputs)
        needed.update(input_port[d.name] for d in listed if d.name in input_port)
    return tuple(spec.name for spec in inputs if spec.name in needed)


# -- start values ---------------------------------------------------------------------------

def start_values(md, table, where):
    """Check a table {variable name: value} against the model description.

    A name may also be a vector base name (`b = [1.0, 0.5]` sets `b[1]`, `b[2]`); a value
    may be `{value, unit}` to convert to the variable's unit, a real one also an arithmetic
    string such as "2*pi".  Returns a list of
    (variable, value) with values of the variable's Python type (float, int, bool, str)."""
    if not isinstance(table, dict):
        raise FMUError(f"{where}: parameter 'start' must be a table of variable names and "
                       f"values, got {table!r}")
    by_name = {v.name: v for v in md.modelVariables}
    out = []
    for name, value in table.items():
        if name in by_name and by_name[name].dimensions:
            variable = by_name[name]
            values = np.ravel(np.asarray(value, dtype=object)) if isinstance(value, list) else None
            if values is None or values.size != size_of(variable):
                raise FMUError(f"{where}: start value of array '{name}' needs a list of "
                               f"{size_of(variable)} values (shape {variable.shape}), got {value!r}")
            _check_settable(variable, where)
            out.append((variable, [_convert(variable, raw, where) for raw in values.tolist()]))
            continue
        if name in by_name:
            pairs = [(by_name[name], value)]
        else:
            elements = _elements(by_name, name)
            if not elements:
                raise FMUError(f"{where}: start value for unknown variable '{name}'"
                               f"{_suggest(name, by_name)}")
            values = value if isinstance(value, (list, tuple)) else None
            if values is None or len(values) != len(elements):
                raise FMUError(f"{where}: start value of '{name}' needs a list of "
                               f"{len(elements)} values (for '{name}[1]'..'{name}[{len(elements)}]'),"
                               f" got {value!r}")
            pairs = list(zip(elements, values))
        for variable, raw in pairs:
            _check_settable(variable, where)
            out.append((variable, _convert(variable, raw, where)))
    return out


def _elements(by_name, base):
    found = []
    while f"{base}[{len(found) + 1}]" in by_name:
        found.append(by_name[f"{base}[{len(found) + 1}]"])
    return found


def _suggest(name, by_name):
    settable = [n for n, v in by_name.items() if v.causality in ("parameter", "input")]
    if not settable:
        return " (the FMU has no parameters or inputs)"
    shown = ", ".join(settable[:12]) + (", ..." if len(settable) > 12 else "")
    return f" (parameters and inputs: {shown})"


def _check_settable(v, where):
    what = f"{where}: cannot set a start value of '{v.name}'"
    if v.variability == "constant":
        raise FMUError(f"{what}: it is a constant")
    if v.causality == "independent":
        raise FMUError(f"{what}: it is the independent variable (time)")
    if v.causality == "calculatedParameter" or v.initial == "calculated" or (
            v.causality in ("output", "local") and v.initial is None):
        raise FMUError(f"{what}: the FMU calculates it ({v.causality})")
    if v.causality == "structuralParameter":
        raise FMUError(f"{what}: structural parameters are not supported")


def _convert(v, raw, where):
    what = f"{where}: start value of '{v.name}' ({v.type})"
    kind = _kind(dtype_of(v.type))
    if isinstance(raw, dict):
        if kind != "float64":
            raise FMUError(f"{what}: only real variables take a {{value, unit}} table")
        if set(raw) != {"value", "unit"}:
            raise FMUError(f"{what}: a table must be {{value = ..., unit = \"...\"}}, got {raw!r}")
        unit = unit_of(v)
        if unit is None:
            raise FMUError(f"{what}: the variable declares no unit to convert '{raw['unit']}' to")
        try:
            factor = units.conversion(raw["unit"], unit)
        except UnitError as exc:
            raise FMUError(f"{what}: {exc}") from None
        raw = _convert(v, raw["value"], where) * factor
    if kind == "float64":
        if isinstance(raw, str):              # plain arithmetic, as block parameters take it
            try:
                raw = expr.evaluate(raw)
            except ValueError:
                pass
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise FMUError(f"{what} must be a number, got {raw!r}")
        value = float(raw)
        if not math.isfinite(value):
            raise FMUError(f"{what} must be finite, got {raw!r}")
    elif kind == "int":
        if isinstance(raw, float) and raw.is_integer():
            raw = int(raw)
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise FMUError(f"{what} must be an integer, got {raw!r}")
        value = raw
    elif kind == "bool":
        if not isinstance(raw, bool):
            raise FMUError(f"{what} must be true or false, got {raw!r}")
        value = raw
    elif v.type == "String":
        if not isinstance(raw, str):
            raise FMUError(f"{what} must be a string, got {raw!r}")
        value = raw
    else:
        raise FMUError(f"{what}: setting variables of type {v.type} is not supported")
    _check_range(v, value, what)
    return value


def _check_range(v, value, what):
    if isinstance(value, (bool, str)):
        return
    for bound, ok in ((v.min, lambda b: value >= b), (v.max, lambda b: value <= b)):
        if bound is not None:
            try:
                limit = float(bound)
            except (TypeError, ValueError):
                continue
            if not ok(limit):
                raise FMUError(f"{what} = {value!r} is outside [{v.min}, {v.max}]")
