"""Diagrams: blocks, wires between ports, subsystems, logged signals."""
import re
from dataclasses import dataclass, field

import numpy as np

from . import units
from .block import Block, Constant as ConstantTime, Param, Port
from .errors import DiagramError, UnitError, located

_BLOCK = re.compile(r"^\s*([A-Za-z_][\w/]*)\.")
_PLAIN = re.compile(r"^[A-Za-z_]\w*(?:\[\d+(?:,\d+)*\])*(?:\.[A-Za-z_]\w*(?:\[\d+(?:,\d+)*\])*)*$")
_INDEXED = re.compile(r"^(.*)\[(\d+)\]$")
_QUOTED = re.compile(r"^'((?:[^'\\]|\\.)*)'(?:\[(\d+)\])?$")


@dataclass(frozen=True)
class Ref:
    """`block.port` (index None) or one element `block.port[i]` (index 0-based here).

    A port name is a plain name (letters, digits and `_`, parts joined by `.`, each part
    with optional indices: `J1.w`, `a[2].b`), or any text in single quotes, with `\'` and
    `\\` inside (`c.'der(x)'`, an FMU's own names).  In `c.x[2]` the `[2]` is an element
    of port `x`, unless the block has a port named `x[2]`: that one is meant."""
    block: str
    port: str
    index: int | None = None

    @staticmethod
    def parse(text, where=""):
        head = _BLOCK.match(text) if isinstance(text, str) else None
        rest = text[head.end():].strip() if head else ""
        quoted, indexed = _QUOTED.match(rest), _INDEXED.match(rest)
        if quoted:
            port, index = re.sub(r"\\(.)", r"\1", quoted.group(1)), quoted.group(2)
        elif head and _PLAIN.match(rest):
            port, index = (indexed.group(1), indexed.group(2)) if indexed else (rest, None)
        else:
            raise DiagramError(f"{where}'{text}' is not a signal reference "
                               f"(write block.port or block.port[i], i from 1; a port name "
                               f"other than letters, digits, '_' and '.' in single quotes)")
        if index is not None and int(index) < 1:
            raise DiagramError(f"{where}'{text}': element indices start at 1")
        return Ref(head.group(1), port, None if index is None else int(index) - 1)

    def __str__(self):
        return f"{self.block}.{quote(self.port)}" + ("" if self.index is None
                                                      else f"[{self.index + 1}]")


def quote(port):
    """A port name as a reference writes it: in single quotes unless it is a plain name
    (`x[2]` is plain: a port of that name is meant before element 2 of a port `x`)."""
    if _PLAIN.match(port):
        return port
    return "'" + port.replace("\\", "\\\\").replace("'", "\\'") + "'"


@dataclass
class Connection:
    src: Ref
    dst: Ref
    where: str = ""          # "file:line: " of its definition, for messages


@dataclass
class Settings:
    """Simulation settings of a diagram (the `[simulation]` table)."""
    t_end: float = 1.0         # the stop time (s)
    t_start: float = 0.0       # the start time (s)
    solver: str = "auto"
    rtol: float = 1e-3
    atol: float = 1e-6
    max_step: float = float("inf")
    output_interval: float | None = None
    fast: bool = True          # use the fused numba plan when every continuous block has a kernel
    force_solver: bool = False  # run the solver set even where the engine refuses it (stiff)
    coupling: object = None    # Co-Simulation coupling (cosim.fmi.coupling.Coupling; None: hold)
    unconnected_inputs: str = "start"   # an FMU input nothing drives keeps its start value
    #                                     ("start", with a warning) or is an error ("error")


SOLVERS = ("auto", "RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA", "CVODE", "Rodas3",
           "ROS34PW2")
MAX_ROWS = 10**7          # rows of an output grid (t_end / output_interval)
MAX_SUBSYSTEM_DEPTH = 32  # levels of subsystems: files, inline tables, SSP systems and archives
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")


def setting_error(key, value):
    """Why a simulation setting's value is refused (None if it is fine): the one rule for
    the [simulation] table, the command line and Python."""
    import math
    if key == "solver":
        return None if value in SOLVERS else f"unknown solver '{value}' (one of {', '.join(SOLVERS)})"
    if key == "unconnected_inputs":
        return None if value in ("start", "error") else (f"'unconnected_inputs' must be "
                                                         f"\"start\" or \"error\", got {value!r}")
    if key == "force_solver":
        return None if isinstance(value, bool) else f"'force_solver' must be true or false, got {value!r}"
    if key == "fast" or value is None:        # None: the default (no output grid)
        return None
    if key == "t_start":
        return None if math.isfinite(value) else f"'t_start' must be a finite number, got {value}"
    if key == "max_step":
        return None if value > 0 else f"'{key}' must be > 0 (inf for no limit), got {value}"
    if not math.isfinite(value) or value <= 0:
        return f"'{key}' must be a finite number > 0, got {value}"
    if key == "rtol" and value >= 1:
        return f"'rtol' must be below 1 (a relative tolerance), got {value}"
    return None


def check_name(name, where=""):
    """DiagramError unless `name` follows the rule for block names."""
    if not isinstance(name, str) or not NAME.match(name):
        shown = repr(name) if len(repr(name)) <= 40 else repr(name)[:40] + "..."
        raise DiagramError(where + f"block name {shown}: a name is a letter or '_' followed by "
                           f"letters, digits or '_', at most 64 characters")


class Diagram:
    """A block diagram: add blocks, connect ports, log signals, simulate."""

    def __init__(self, name="diagram", source=None):
        self.name = name
        self.source = source
        self.blocks: dict[str, Block] = {}
        self.connections: list[Connection] = []
        self.logged: list[Ref] = []
        self.unused: list[Ref] = []
        self.settings = Settings()
        self.inports: dict[str, list[Ref]] = {}     # subsystem interface
        self.outports: dict[str, Ref] = {}
        self.metrics: dict = {}
        self.warnings: list[str] = []

    # -- building -----------------------------------------------------------------------
    def add(self, block):
        """Add a block (its name must be new); returns it."""
        if block.name in self.blocks:
            raise DiagramError(self._where() + f"two blocks are named '{block.name}'")
        check_name(block.name, self._where())
        self.blocks[block.name] = block
        return block

    def connect(self, src, dst, where=""):
        """Wire output `src` ('block.port' or 'block.port[i]') to input `dst`."""
        where = where or self._where()
        self.connections.append(Connection(Ref.parse(src, where), Ref.parse(dst, where), where))

    def log(self, *refs):
        """Record these outputs in the result (all outputs if nothing is logged)."""
        for r in refs:
            self.logged.append(Ref.parse(r, self._where()))

    def mark_unused(self, *refs):
        """These outputs are left unconnected on purpose: no warning (Simulink's Terminator)."""
        for r in refs:
            self.unused.append(Ref.parse(r, self._where()))

    def inport(self, name, *targets):
        """Subsystem input `name` drives these inner inputs."""
        self.inports[name] = [Ref.parse(t, self._where()) for t in targets]

    def outport(self, name, source):
        """Subsystem output `name` is driven by this inner output."""
        self.outports[name] = Ref.parse(source, self._where())

    def _where(self):
        return f"{self.source}: " if self.source else ""

    # -- use --------------------------------------------------------------------------
    # The layers above give how a diagram compiles (cosim.plan) and runs (cosim.simulate):
    # the facade, cosim/__init__.py, sets these two, so that this module imports neither.
    compiler = None
    runner = None
    drawer = None      # cosim.draw, set by the facade too

    def draw(self, out=None, depth=0, subsystem=None):
        """The picture of the diagram (cosim.draw): SVG text, or written to `out` (.svg,
        .png, .pdf); subsystems opened `depth` levels deep, or only `subsystem`'s inside."""
        return Diagram.drawer(self, out, depth=depth, subsystem=subsystem)

    def _repr_svg_(self):
        """Jupyter shows a diagram as its picture."""
        return self.draw()

    def compile(self, **options):
        """Validate and compile into a Plan (see cosim.plan)."""
        return Diagram.compiler(self, **options)

    def check(self):
        """Validate; returns the flat diagram (blocks, wires) and the list of warnings."""
        return flatten(self)

    def simulate(self, t_end=None, progress=False, **options):
        """Run the diagram; options override the [simulation] settings. Returns a Result."""
        return Diagram.runner(self, t_end=t_end, progress=progress, **options)


class Subsystem(Block):
    """A diagram used as one block; its ports are the diagram's inports and outports."""

    def __init__(self, name, diagram):
        self.diagram = diagram
        super().__init__(name)

    @classmethod
    def type_name(cls):
        return "Subsystem"

    def setup(self):
        inner = self.diagram
        for port_name, targets in inner.inports.items():
            found = [_port_of(inner, t, "input") for t in targets]
            ports, targets = [f[1] for f in found], [f[2] for f in found]
            if not ports:
                raise DiagramError(inner._where() + f"subsystem input '{port_name}' drives nothing")
            sizes = [1 if t.index is not None else p.size for t, p in zip(targets, ports)]
            if len(set(sizes)) > 1:
                raise DiagramError(inner._where() + f"subsystem input '{port_name}' drives inputs "
                                   f"of different sizes: " + ", ".join(
                                       f"'{t}' ({n})" for t, n in zip(targets, sizes)))
            size = sizes[0]
            unit = next((p.unit for p in ports if p.unit), None)
            self.add_input(port_name, size, unit)
        for port_name, source in inner.outports.items():
            _, port, source = _port_of(inner, source, "output")
            size = 1 if source.index is not None else port.size
            self.add_output(port_name, size, port.unit, feedthrough=True)


def _port_of(diagram, ref, kind, where=None):
    """(block, port, ref) that `ref` names in `diagram`, kind "input" or "output", with ref
    rewritten to the port's own name (an alias resolved, `x[2]` naming a port `x[2]`);
    DiagramError prefixed with `where` if there is none (given for a wire, whose error
    also lists the blocks; else the diagram's file, for a subsystem's interface)."""
    block = diagram.blocks.get(ref.block)
    if block is None:
        known = _known(diagram) if where is not None else ""
        where = diagram._where() if where is None else where
        raise DiagramError(where + f"unknown block '{ref.block}' in '{ref}'" + known)
    find = block.input if kind == "input" else block.output_port
    whole = ref.port if ref.index is None else f"{ref.port}[{ref.index + 1}]"
    for name, index in ((whole, None), (ref.port, ref.index)):
        try:
            port = find(name)
        except KeyError:
            found = block.port_named(name, kind)
            if found is None:
                continue
            port, element = found
            if element is not None:
                if index is not None:
                    continue
                index = element
        return block, port, Ref(ref.block, port.name, index)
    try:
        find(ref.port)
    except KeyError as exc:
        raise DiagramError((diagram._where() if where is None else where) + exc.args[0]) from None


@dataclass
class FlatDiagram:
    """A diagram with subsystems flattened: leaf blocks by path name and element wires."""
    blocks: dict = field(default_factory=dict)          # "sub/inner" -> Block
    wires: dict = field(default_factory=dict)           # (block, input, element) -> (block, output, element)
    logged: list = field(default_factory=list)          # (block, output), (block, output, element)
    #   or (block, output, element, column name) for a subsystem's output, named as logged
    warnings: list = field(default_factory=list)
    unused: set = field(default_factory=set)            # (block, output) without warning
    hidden: set = field(default_factory=set)            # blocks made by flatten (start values)


def flatten(diagram):
    """Flatten subsystems and check every wire: ports, sizes, dtypes, units, drivers."""
    flat = FlatDiagram()
    _flatten_into(diagram, "", flat)
    if not flat.blocks:
        raise DiagramError(diagram._where() + "the diagram has no blocks")
    # every input element has a driver; one with a start value (an FMU's) may keep it
    keep = diagram.settings.unconnected_inputs == "start"
    held = {}
    for name, block in flat.blocks.items():
        for port in block.inputs:
            for i in range(port.size):
                if (name, port.name, i) not in flat.wires:
                    if keep and port.start is not None:
                        held.setdefault((name, port.name), (port, []))[1].append(i)
                        continue
                    elem = f"[{i + 1}]" if port.size > 1 else ""
                    raise DiagramError(diagram._where() +
                                       f"input '{name}.{quote(port.name)}{elem}' is not connected")
    if held:
        _hold_start_values(flat, held)
    used = {(b, o) for (b, o, _) in flat.wires.values()}
    logged_ports = {(entry[0], entry[1]) for entry in flat.logged} | flat.unused
    for name, block in flat.blocks.items():
        for port in block.outputs:
            if (name, port.name) not in used and (name, port.name) not in logged_ports and flat.logged:
                flat.warnings.append(f"output '{name}.{port.name}' is neither connected nor logged")
    diagram.warnings = flat.warnings
    return flat


class StartValues(Block):
    """The start values that inputs nothing drives keep (a source made by `flatten`, in
    no diagram and logged nowhere)."""

    params = {"values": Param([], kind="any"), "unit": Param("", kind="str"),
              "dtype": Param("float64", kind="str")}

    def setup(self):
        self.add_output("y", len(self.values), self.unit or None, dtype=self.dtype)
        self.sample_time = ConstantTime()

    def output(self, t, x, d, u):
        return (np.array(self.values, dtype=float),)


def _hold_start_values(flat, held):
    """Drive each unconnected input element that has a start value from a StartValues block
    `block.port:start` (first in the plan's order), with a warning naming them."""
    sources, names = {}, []
    for (name, _), (port, elements) in held.items():
        source = f"{name}.{port.name}:start"
        sources[source] = StartValues(source, values=[port.start[i] for i in elements],
                                      unit=port.unit or "", dtype=port.dtype)
        for k, i in enumerate(elements):
            flat.wires[(name, port.name, i)] = (source, "y", k)
        names.append(f"{name}.{quote(port.name)}" + ("" if len(elements) == port.size else
                     "[" + ",".join(str(i + 1) for i in elements) + "]"))
    flat.blocks = {**sources, **flat.blocks}
    flat.hidden.update(sources)
    shown = ", ".join(names[:10]) + (f" and {len(names) - 10} more" if len(names) > 10 else "")
    flat.warnings.append(f"unconnected inputs keep their start values: {shown} "
                         f"([simulation] unconnected_inputs = \"error\" refuses them)")


def _flatten_into(diagram, prefix, flat):
    for name, block in diagram.blocks.items():
        if isinstance(block, Subsystem):
            _flatten_into(block.diagram, prefix + name + "/", flat)
        else:
            flat.blocks[prefix + name] = block
    for conn in diagram.connections:
        src_block, src_port, src_elems = _resolve_source(diagram, prefix, conn.src, conn.where)
        for dst_block, dst_port, dst_elems in _resolve_targets(diagram, prefix, conn.dst, conn.where):
            if len(src_elems) != len(dst_elems):
                raise DiagramError(conn.where + f"'{conn.src}' ({len(src_elems)} element(s)) cannot "
                                   f"drive '{conn.dst}' ({len(dst_elems)} element(s))")
            _check_types(flat, conn, (src_block, src_port), (dst_block, dst_port))
            for s, d in zip(src_elems, dst_elems):
                key = (dst_block, dst_port, d)
                if key in flat.wires:
                    old = flat.wires[key]
                    raise DiagramError(conn.where + f"input '{conn.dst}' has two drivers: "
                                       f"'{_name(flat, old)}' and '{conn.src}'")
                flat.wires[key] = (src_block, src_port, s)
    for ref in diagram.unused:
        src_block, src_port, _ = _resolve_source(diagram, prefix, ref, diagram._where())
        flat.unused.add((src_block, src_port))
    for ref in diagram.logged:
        src_block, src_port, elems = _resolve_logged(diagram, prefix, ref, diagram._where())
        outer = diagram.blocks.get(ref.block)
        if isinstance(outer, Subsystem):     # a subsystem's output keeps the name it was logged by
            size = outer.output_port(ref.port).size
            for j, e in zip([ref.index] if ref.index is not None else range(size), elems):
                column = f"{prefix}{ref.block}.{ref.port}" + (f"[{j + 1}]" if size > 1 else "")
                flat.logged.append((src_block, src_port, e, column))
        elif src_port not in (ref.port, f"{ref.port}[{(ref.index or 0) + 1}]") \
                and "/" not in ref.block:        # by an alias: the column is named as logged
            size = flat.blocks[src_block].output_port(src_port).size
            whole = len(elems) == size and size > 1 and ref.index is None
            for j, e in enumerate(elems):
                column = (f"{prefix}{ref.block}.{ref.port}"
                          + ("" if ref.index is None else f"[{ref.index + 1}]")
                          + (f"[{j + 1}]" if whole else ""))
                flat.logged.append((src_block, src_port, e, column))
        elif ref.index is None and len(elems) == flat.blocks[src_block].output_port(src_port).size \
                and elems == list(range(len(elems))):
            flat.logged.append((src_block, src_port))
        else:
            flat.logged.extend((src_block, src_port, e) for e in elems)


def _resolve_logged(diagram, prefix, ref, where):
    """Like _resolve_source, also for an inner signal by path ('sub/inner.y', as in the result)."""
    head, sep, rest = ref.block.partition("/")
    if not sep:
        return _resolve_source(diagram, prefix, ref, where)
    block = diagram.blocks.get(head)
    if not isinstance(block, Subsystem):
        raise DiagramError(where + f"'{ref}': '{head}' is not a subsystem" + _known(diagram))
    return _resolve_logged(block.diagram, prefix + head + "/", Ref(rest, ref.port, ref.index), where)


def _resolve_source(diagram, prefix, ref, where):
    """Leaf (block path, output port, element list) behind an output reference."""
    block, port, ref = _port_of(diagram, ref, "output", where)
    elems = _elements(ref, port, where)
    if isinstance(block, Subsystem):
        inner_ref = block.diagram.outports[ref.port]
        b, p, inner_elems = _resolve_source(block.diagram, prefix + ref.block + "/", inner_ref, where)
        return b, p, [inner_elems[e] for e in elems]
    return prefix + ref.block, ref.port, elems


def _resolve_targets(diagram, prefix, ref, where):
    """Leaf (block path, input port, element list) triples behind an input reference."""
    block, port, ref = _port_of(diagram, ref, "input", where)
    elems = _elements(ref, port, where)
    if not isinstance(block, Subsystem):
        return [(prefix + ref.block, ref.port, elems)]
    out = []
    for inner_ref in block.diagram.inports[ref.port]:
        for b, p, inner_elems in _resolve_targets(block.diagram, prefix + ref.block + "/", inner_ref, where):
            out.append((b, p, [inner_elems[e] for e in elems]))
    return out


def _elements(ref, port, where):
    if ref.index is None:
        return list(range(port.size))
    if ref.index >= port.size:
        raise DiagramError(where + f"'{ref}': element {ref.index + 1} is out of range "
                           f"(port '{ref.port}' has {port.size})")
    return [ref.index]


def _check_types(flat, conn, src, dst):
    src_port = _leaf_port(flat, src, "output")
    dst_port = _leaf_port(flat, dst, "input")
    if src_port.dtype != dst_port.dtype:
        raise DiagramError(conn.where + f"'{conn.src}' is {src_port.dtype} but '{conn.dst}' "
                           f"is {dst_port.dtype} (convert it with a DataTypeConversion block)")
    if src_port.unit and dst_port.unit:
        try:
            ok = units.same(src_port.unit, dst_port.unit)     # also an unknown unit spelt alike
        except UnitError as exc:
            raise DiagramError(conn.where + f"'{conn.src}' -> '{conn.dst}': {exc}") from None
        if not ok:
            how = units.how_to_convert(src_port.unit, dst_port.unit)
            raise DiagramError(conn.where + f"unit mismatch: '{conn.src}' is in '{src_port.unit}' "
                               f"but '{conn.dst}' expects '{dst_port.unit}'"
                               + (f"; {how}" if how else ""))
    elif dst_port.unit and not src_port.unit:
        flat.warnings.append(f"'{conn.src}' has no unit but '{conn.dst}' expects "
                             f"'{dst_port.unit}'")


def _leaf_port(flat, key, kind) -> Port:
    block = flat.blocks[key[0]]
    return block.input(key[1]) if kind == "input" else block.output_port(key[1])


def _known(diagram):
    names = ", ".join(sorted(diagram.blocks)) or "none"
    return f" (blocks: {names})"


def _name(flat, wire):
    b, p, e = wire
    return f"{b}.{p}" + (f"[{e + 1}]" if flat.blocks[b].output_port(p).size > 1 else "")


__all__ = ["Diagram", "Subsystem", "Ref", "Connection", "Settings", "flatten", "located"]
