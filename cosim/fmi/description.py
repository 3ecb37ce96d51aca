"""An FMU's model description, read and checked: what makes a simulation undefined is
refused (one line naming the variable), what only breaks the standard is a warning.

Refused: what cosim.fmi.unpack.read_document refuses (no modelDescription.xml, XML that does
not parse or has a DTD, FMI versions other than 2 and 3),
what fmpy cannot resolve (an undefined declaredType, a derivative, dimension or
ModelStructure reference to no variable, an illegal causality/variability pair), sizes
beyond cosim.block.MAX_ELEMENTS (numberOfEventIndicators, an array's elements), variable
names used twice, longer than MAX_NAME or with a control character (a name becomes a port
and a CSV column: two 'y' were merged into one port y[2], a newline forged lines).
Warned (with `validate`, the default): departures from the FMI schema (e.g. an attribute it
does not know) and fmpy's rules (missing start values, units not defined), a min above its
max (the range is then not checked), a NaN start.  `validate = false` skips the schema
and those rules, as fmpy's `validate=False` does.

Units: a unit string the Modelica grammar of cosim.units knows is used as it is; one it
does not know but that <UnitDefinitions> defines by a <BaseUnit> (kg, m, s, A, K, mol, cd,
rad, factor, offset) is declared with that meaning (cosim.units.declare); any other, or one
the FMU defines against the grammar's meaning, leaves the port without a unit (a warning).
"""
import io
import logging
import math
import os
import re
import zipfile
from functools import lru_cache

import fmpy

from cosim import units
from cosim.block import MAX_ELEMENTS
from cosim.errors import UnitError

from .errors import FMUError
from .unpack import read_document

log = logging.getLogger("cosim")
MAX_WARNINGS = 5            # problems quoted in one warning line (then "and N more")
MAX_NAME = 1000             # characters of a variable's name
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_BASE = (("m", "[length]"), ("kg", "[mass]"), ("s", "[time]"), ("A", "[current]"),
         ("K", "[temperature]"), ("rad", "[angle]"), ("mol", "[substance]"), ("cd", "[luminosity]"))


def read(path, where, validate=True):
    """The fmpy ModelDescription of an .fmu file, checked (FMUError naming `where`)."""
    data, root = read_document(path, where)
    _check_count(root.get("numberOfEventIndicators"), "numberOfEventIndicators", where)
    _check_dimensions(root, where)
    checked = io.BytesIO()
    with zipfile.ZipFile(checked, "w") as copy:       # fmpy reads the document checked above
        copy.writestr("modelDescription.xml", data)
    try:
        md = fmpy.read_model_description(checked, validate=False)
    except KeyError as exc:
        raise FMUError(f"{where}: invalid modelDescription.xml: it refers to value reference "
                       f"{exc.args[0]}, which no variable has") from None
    except Exception as exc:
        text = "; ".join(getattr(exc, "problems", None) or [str(exc)])
        raise FMUError(f"{where}: invalid modelDescription.xml: {text}") from None
    names = set()
    for v in md.modelVariables:
        _check_name(v.name, names, where)
        if v.dimensions:
            n = math.prod(v.shape)
            if not 0 < n <= MAX_ELEMENTS:
                raise FMUError(f"{where}: variable '{v.name}' has {n} elements (shape {v.shape}; "
                               f"from 1 to {MAX_ELEMENTS} are supported)")
            given = len(v.start.split()) if isinstance(v.start, str) else None
            fixed = all(d.variable is None for d in v.dimensions)   # not sized by a parameter
            if fixed and given not in (None, 1, n):       # the elements were set to zeros
                raise FMUError(f"{where}: variable '{v.name}' has {given} start values for its "
                               f"{n} elements")
    _check_count(md.numberOfContinuousStates, "the number of continuous states", where)
    problems = _problems(md, root) if validate else []
    problems += _values(md)
    if problems:
        more = f" (and {len(problems) - MAX_WARNINGS} more)" if len(problems) > MAX_WARNINGS else ""
        log.warning("%s: modelDescription.xml: %s%s", where, "; ".join(problems[:MAX_WARNINGS]), more)
    return md


def _check_name(name, seen, where):
    """FMUError unless the variable's name is new (not in `seen`, added), at most MAX_NAME
    characters and without control characters."""
    if len(name) > MAX_NAME:
        raise FMUError(f"{where}: variable {name[:40]!r}...: a name of {len(name)} characters "
                       f"(at most {MAX_NAME})")
    if _CONTROL.search(name):
        raise FMUError(f"{where}: variable {name!r}: a name with a control character")
    if name in seen:
        raise FMUError(f"{where}: variable '{name}' is declared twice (FMI requires unique "
                       f"names)")
    seen.add(name)


def _check_count(value, what, where):
    try:
        n = int(value or 0)
    except ValueError:
        raise FMUError(f"{where}: {what} = {value!r} is not a whole number") from None
    if not 0 <= n <= MAX_ELEMENTS:
        raise FMUError(f"{where}: {what} = {n} (from 0 to {MAX_ELEMENTS} are supported)")


def _check_dimensions(root, where):
    """FMUError naming the variable for an FMI 3 <Dimension> that gives no size: a start that
    is not a whole number, a reference to the variable itself or to one whose start is not a
    whole number (fmpy failed on int(None) or int('1 2')).  A reference to no variable is
    fmpy's to report."""
    variables = [v for v in root.iterfind("ModelVariables/*") if isinstance(v.tag, str)]
    by_reference = {v.get("valueReference"): v for v in variables}
    for v in variables:
        for d in v.iterfind("Dimension"):
            start, reference = d.get("start"), d.get("valueReference")
            if start is not None:
                if not _whole(start):
                    raise FMUError(f"{where}: variable '{v.get('name')}': <Dimension start="
                                   f"{start[:40]!r}> is not a whole number")
                continue
            target = by_reference.get(reference)
            if target is v:
                raise FMUError(f"{where}: variable '{v.get('name')}': its <Dimension> refers to "
                               f"its own value reference {reference}: an array cannot be sized "
                               f"by itself (a dimension refers to a structural parameter)")
            if target is not None and not _whole(target.get("start")):
                size = target.get("start")
                size = "has no start value" if size is None else \
                    f"has the start {size[:40]!r}, not a whole number"
                raise FMUError(f"{where}: variable '{v.get('name')}': its <Dimension> refers to "
                               f"'{target.get('name')}' (value reference {reference}), which {size}")


def _whole(text):
    """True for the text of a whole number (a size)."""
    try:
        return text is not None and int(text) >= 0
    except ValueError:
        return False


def _problems(md, root):
    """Departures from the FMI schema and from fmpy's rules, as text."""
    from fmpy.validation import validate_model_description
    schema = _schema(md.fmiMajorVersion)
    found = []
    if not schema.validate(root):
        found += [f"line {e.line}: {e.message} (FMI schema)" for e in schema.error_log]
    return found + validate_model_description(md)


@lru_cache(maxsize=2)
def _schema(fmi):
    from lxml import etree
    folder = os.path.join(os.path.dirname(fmpy.__file__), "schema", f"fmi{fmi}")
    return etree.XMLSchema(file=os.path.join(folder, f"fmi{fmi}ModelDescription.xsd"))


def _values(md):
    """Variables whose declared range or start makes no sense (warned, never refused)."""
    found = []
    for v in md.modelVariables:
        low, high = _number(v.min), _number(v.max)
        if low is not None and high is not None and low > high:
            found.append(f"variable '{v.name}' has min = {v.min} > max = {v.max} (its range is "
                         f"not checked)")
        if isinstance(v.start, str) and "nan" in v.start.lower().split():
            found.append(f"variable '{v.name}' has the start value NaN")
    return found


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def has_range(v):
    """False for a variable whose min is above its max (its range is not checked)."""
    low, high = _number(v.min), _number(v.max)
    return low is None or high is None or low <= high


class Units:
    """The units of one FMU: its port units from its unit strings and <UnitDefinitions>."""

    def __init__(self, md, where):
        self.where = where
        self.defined = {u.name: u.baseUnit for u in md.unitDefinitions}
        self.memo = {}

    def port_unit(self, unit, variable):
        """The unit a port of `variable` (a name) gets for its unit string: the string, or
        None with a warning when it means nothing here."""
        if unit is None:
            return None
        if unit not in self.memo:
            self.memo[unit] = self._meaning(unit)
        problem = self.memo[unit]
        if problem is None:
            return unit
        if problem:                  # warned once per unit string, naming the first variable
            log.warning("%s: variable '%s': %s; its port has no unit (and so has every port "
                        "in '%s')", self.where, variable, problem, unit)
            self.memo[unit] = ""
        return None

    def _meaning(self, unit):
        """None when `unit` means something (declared from its <BaseUnit> if it must be),
        else why not."""
        base = self.defined.get(unit)
        if base is not None:
            key = {dim: name for name, dim in _BASE}
            exponents = tuple(int(getattr(base, key[dim])) for dim in units.DIMENSIONS)
            try:
                units.declare(unit, float(base.factor), exponents, float(base.offset))
            except UnitError as exc:
                return str(exc)
            return None
        try:
            units.parse(unit)
        except UnitError as exc:
            return f"{exc} (and <UnitDefinitions> gives it no <BaseUnit>)"
        return None
