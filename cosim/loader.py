"""Diagram files (TOML) -> Diagram. Loading never executes code from the file.

    name = "joint step"                 # optional
    connections = ["step.y -> sum.u1", ["sum.y", "pid.e"]]
    log = ["robot.qa", "controller.tau[1]"]
    unused = ["robot.qad"]              # outputs left unconnected on purpose (no warning)

    [simulation]                        # t_start, t_end (the stop time), solver, rtol, atol,
                                        # max_step, output_interval, fast, force_solver,
                                        # unconnected_inputs
    t_end = 5.0

    [blocks.step]                       # one table per block: type + parameters
    type = "Step"
    final = {value = [50, 20, 40], unit = "deg"}

    [blocks.ctrl]                       # a subsystem: from a file, or [subsystems.NAME] inline
    type = "Subsystem"
    file = "pid_subsystem.toml"         # relative to this file
    set = {"pid.kp" = 2.0}              # overrides of inner parameters

    [blocks.plant]                      # an SSP archive as one block (cosim.ssp): its
    type = "SSP"                        # root connectors are the ports; `set` takes FMU
    file = "plant.ssp"                  # options and start values ("robot.m2"); `load`
                                        # also reads an .ssp as a whole diagram

A subsystem file (or inline table) adds `inputs = {e = ["pid.e"]}` and
`outputs = {u = "pid.y"}`. Values are literals, `{value, unit}` tables, or
plain arithmetic strings such as "2*pi/3" (parsed, never evaluated).

Limits: a file (the diagram or a subsystem's) is a regular file of at most MAX_FILE_BYTES;
values nest at most MAX_NESTING levels; subsystems (SSP files too) nest at most MAX_SUBSYSTEM_DEPTH levels
and never include themselves (files by identity, so a symlink or `./x/../x.toml` is the
same file); a subsystem file lies in the top diagram's folder or below it.
"""
import importlib.util
import os
import re
import tomllib

from . import infiles, registry
from .block import Param
from .diagram import MAX_SUBSYSTEM_DEPTH, Diagram, Subsystem, check_name, setting_error
from .errors import CosimError, DiagramError

MAX_FILE_BYTES = 64 * 2**20
_MODULE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
MAX_NESTING = 32

TOP_KEYS = {"name", "description", "simulation", "blocks", "connections", "log", "unused",
            "subsystems", "inputs", "outputs", "metrics", "figures"}
SIM_KEYS = {"t_start": float, "t_end": float, "solver": str, "rtol": float, "atol": float, "max_step": float,
            "output_interval": float, "fast": bool, "force_solver": bool, "unconnected_inputs": str}


def load(path, overrides=None, allow_import=()):
    """Load a diagram file; overrides map 'block.param' (or 'sub/inner.param') to values;
    allow_import names modules whose block classes type strings may import (see registry)."""
    path = os.fspath(path)
    if path.lower().endswith((".ssp", ".ssd")):         # an SSP archive (cosim.ssp)
        from .ssp.importer import load_ssp
        overrides = dict(overrides or {})
        diagram = load_ssp(path, overrides)
        if overrides:
            raise DiagramError(f"{path}: --set {sorted(overrides)[0]}: no such component in the SSP")
        return diagram
    with registry.allowing(allow_import):
        return _load(path, overrides)


def loads(text, path, allow_import=()):
    """A diagram from TOML `text` as if it were the file at `path` (which need not exist):
    its folder resolves subsystem and FMU files, its name is in the messages."""
    path = os.fspath(path)
    data = _parse(text, path)
    try:
        info = os.stat(path)
        identity = ("file", info.st_dev, info.st_ino)
    except OSError:
        identity = ("text", os.path.realpath(path))
    with registry.allowing(allow_import):
        return _load(path, None, (identity, text, data))


def _load(path, overrides, read=None):
    identity, text, data = read or _read(path, "", "diagram file")
    overrides = dict(overrides or {})
    for key, value in overrides.items():
        _check_nesting(value, f"{path}: --set {key}: ")
    root = os.path.dirname(os.path.realpath(path))
    diagram = _build(data, path, text.splitlines(), overrides, stack=(identity,), root=root)
    if overrides:
        key = sorted(overrides)[0]
        raise DiagramError(f"{path}: --set {key}: no such block parameter in the diagram")
    from . import figures, metrics
    loc = _Locator(path, text.splitlines(), "")
    for table, check in (("metrics", metrics.validate), ("figures", figures.validate)):
        if table in data:
            try:
                check(data[table], diagram)
            except CosimError as exc:
                raise DiagramError(loc.at(table, None) + str(exc)) from None
    return diagram


def _read(path, context, what):
    """(identity, text, data) of a TOML file: a regular file within the size limit;
    context: what leads to it in messages ("" for the top file)."""
    where = context + path
    text = infiles.read_text(path, MAX_FILE_BYTES, what, DiagramError, where)
    info = os.stat(path)
    return ("file", info.st_dev, info.st_ino), text, _parse(text, path)


def _parse(text, path):
    """The data of a diagram's TOML text; DiagramError naming the file when it is not TOML or
    nests more than MAX_NESTING levels."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DiagramError(f"{path}: not a valid TOML file ({exc})") from None
    except RecursionError:
        raise DiagramError(f"{path}: values nest too deeply (at most {MAX_NESTING} levels)") from None
    _check_nesting(data, f"{path}: ")
    return data


def _check_nesting(value, where):
    """DiagramError if lists and tables nest deeper than MAX_NESTING (checked without recursion)."""
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > MAX_NESTING:
            raise DiagramError(where + f"values nest more than {MAX_NESTING} levels")
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)


def _build(data, path, lines, overrides, stack, root, prefix="", table="", subsystems=None):
    loc = _Locator(path, lines, table)
    unknown = sorted(set(data) - TOP_KEYS - ({"type", "file", "diagram", "set"} if table else set()))
    if unknown:
        raise DiagramError(loc.at(None, unknown[0]) + f"unknown key '{unknown[0]}' "
                           f"(known: {', '.join(sorted(TOP_KEYS))})")
    diagram = Diagram(str(data.get("name", os.path.splitext(os.path.basename(path))[0])), path)
    diagram.description = str(data.get("description", ""))
    sim = data.get("simulation", {})
    _expect(sim, dict, loc, None, "simulation")
    for key, value in sim.items():
        if key == "coupling":
            from .fmi.coupling import parse
            diagram.settings.coupling = parse(value, loc.at("simulation", key))
            continue
        if key not in SIM_KEYS:
            raise DiagramError(loc.at("simulation", key) + f"unknown simulation setting '{key}' "
                               f"(known: {', '.join(SIM_KEYS)}, coupling)")
        kind = SIM_KEYS[key]
        ok = isinstance(value, bool) if kind is bool else (
            isinstance(value, (int, float)) and not isinstance(value, bool) if kind is float
            else isinstance(value, str))
        if not ok:
            raise DiagramError(loc.at("simulation", key) + f"'{key}' must be a {kind.__name__}, "
                               f"got {value!r}")
        problem = setting_error(key, value)
        if problem:
            raise DiagramError(loc.at("simulation", key) + problem)
        setattr(diagram.settings, key, float(value) if kind is float else value)
    subsystems = dict(subsystems or {})
    _expect(data.get("subsystems", {}), dict, loc, None, "subsystems")
    subsystems.update(data.get("subsystems", {}))
    blocks = data.get("blocks", {})
    _expect(blocks, dict, loc, None, "blocks")
    for name, spec in blocks.items():
        try:
            check_name(name)
        except DiagramError as exc:       # a line only for a name short enough to search for
            where = loc.at(f"blocks.{name}", None) if len(name) <= 1000 and "\n" not in name \
                else f"{path}: "
            raise DiagramError(where + str(exc)) from None
        _expect(spec, dict, loc, None, f"blocks.{name}")
        diagram.add(_block(name, dict(spec), path, lines, overrides, stack, root, prefix,
                           subsystems, loc))
    conns = data.get("connections", [])
    _expect(conns, list, loc, None, "connections")
    for item in conns:
        first = item[0] if isinstance(item, list) and item else item
        where = loc.line_of_text(first if isinstance(first, str) else "")
        if isinstance(item, str) and "->" in item:
            src, dst = (s.strip() for s in item.split("->", 1))
        elif isinstance(item, list) and len(item) == 2 and all(isinstance(s, str) for s in item):
            src, dst = item
        else:
            raise DiagramError(where + f"connection {item!r} must be \"a.y -> b.u\" or [\"a.y\", \"b.u\"]")
        diagram.connect(src, dst, where)
    logged = data.get("log", [])
    _expect(logged, list, loc, None, "log")
    for ref in logged:
        diagram.log(ref)
    unused = data.get("unused", [])
    _expect(unused, list, loc, None, "unused")
    diagram.mark_unused(*unused)
    for key in ("inputs", "outputs"):
        _expect(data.get(key, {}), dict, loc, None, key)
    for name, targets in data.get("inputs", {}).items():
        targets = [targets] if isinstance(targets, str) else targets
        if not isinstance(targets, list):
            raise DiagramError(loc.at(None, "inputs") + f"input '{name}' must name inner inputs "
                               f"(\"block.port\" or a list of them), got {targets!r}")
        diagram.inport(name, *targets)
    for name, source in data.get("outputs", {}).items():
        diagram.outport(name, source)
    diagram.metrics = data.get("metrics", {})
    diagram.figures = dict(data.get("figures", {}))
    return diagram


def _block(name, spec, path, lines, overrides, stack, root, prefix, subsystems, loc):
    type_name = spec.pop("type", None)
    if not isinstance(type_name, str):
        raise DiagramError(loc.at(f"blocks.{name}", None) + f"block '{name}' needs a 'type' "
                           f"(see `cosim blocks`)")
    full = prefix + name
    if type_name == "SSP" or (type_name == "Subsystem" and str(spec.get("file", "")).lower().endswith(".ssp")):
        return _ssp_subsystem(name, spec, path, overrides, full, loc, stack, root)
    if type_name == "Subsystem":
        return _subsystem(name, spec, path, lines, overrides, stack, root, full, subsystems, loc)
    try:
        cls = registry.resolve(type_name)
    except DiagramError as exc:
        raise DiagramError(loc.at(f"blocks.{name}", "type") + f"block '{name}': {exc}") from None
    for key in list(overrides):
        if key.startswith(full + "."):          # block.param, or block.param.key... in a table
            param, *keys = key[len(full) + 1:].split(".")
            if param not in cls.params:
                raise DiagramError(f"--set {key}: block '{full}' ({type_name}) has no parameter "
                                   f"'{param}' (known: {', '.join(sorted(cls.params))})")
            spec[param] = _set_in(spec.get(param, cls.params[param].default), keys,
                                  overrides.pop(key), key)
    base = os.path.dirname(os.path.abspath(path))
    for key, value in spec.items():
        p = cls.params.get(key)
        if isinstance(p, Param) and p.kind == "path" and isinstance(value, str) and value:
            spec[key] = _file_path(value, base, loc.at(f"blocks.{name}", key))
    try:
        return cls(name, **spec)
    except CosimError as exc:
        key = _key_in(str(exc), spec)
        equation = getattr(exc, "equation", None)       # an Equations block's: its own line
        where = loc.in_table(f"blocks.{name}", equation) if equation else loc.at(f"blocks.{name}", key)
        raise DiagramError(where + str(exc)) from None


SHIPPED_PACKAGES = ("cosim_blocks", "cosim_fmus")


def _file_path(value, base, where):
    """A path parameter: 'package:NAME/file' is a file that a package ships (the shipped
    cosim_blocks and cosim_fmus, or one the user allows to be imported: see registry), found
    where the package is installed, a wheel too; a relative path is relative to the
    diagram's folder."""
    if not value.startswith("package:"):
        return value if os.path.isabs(value) else os.path.normpath(os.path.join(base, value))
    package, _, inner = value[len("package:"):].partition("/")
    parts = [part for part in inner.split("/") if part]
    if not _MODULE_NAME.match(package) or not parts or any(part in (".", "..") for part in parts):
        raise DiagramError(where + f"'{value}' is not 'package:NAME/file' (a file inside a package)")
    top = package.split(".")[0]
    if top not in SHIPPED_PACKAGES and not any(package == m or package.startswith(m + ".")
                                               for m in registry.allowed()):
        raise DiagramError(where + f"'{value}': package '{package}' is not allowed (allow it with "
                           f"--allow-import {top})")
    try:
        spec = importlib.util.find_spec(package)
    except ImportError:
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise DiagramError(where + f"'{value}': no installed package '{package}'")
    return os.path.join(list(spec.submodule_search_locations)[0], *parts)


def _set_in(table, keys, value, key):
    """`value` at the path `keys` inside a copy of a table parameter (no keys: value)."""
    if not keys:
        return value
    if not isinstance(table, dict):
        raise DiagramError(f"--set {key}: '{key.rsplit('.', len(keys))[0]}' is not a table")
    table = dict(table)
    table[keys[0]] = _set_in(table.get(keys[0], {}), keys[1:], value, key)
    return table


def _subsystem(name, spec, path, lines, overrides, stack, root, full, subsystems, loc):
    where = loc.at(f"blocks.{name}", None)
    if len(stack) > MAX_SUBSYSTEM_DEPTH:
        raise DiagramError(where + f"subsystem '{name}': subsystems nest more than "
                           f"{MAX_SUBSYSTEM_DEPTH} levels")
    settings = spec.pop("set", {})
    _expect(settings, dict, loc, f"blocks.{name}", "set")
    for key in ("file", "diagram"):
        if key in spec and not isinstance(spec[key], str):
            raise DiagramError(loc.at(f"blocks.{name}", key) + f"subsystem '{name}': '{key}' must "
                               f"be a string, got {spec[key]!r}")
    if "file" in spec:
        sub_path = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), spec.pop("file")))
        real = os.path.realpath(sub_path)
        if os.path.commonpath([root, real]) != root:
            raise DiagramError(where + f"subsystem '{name}': file '{sub_path}' lies outside the "
                               f"diagram's folder {root} (subsystem files must lie in it or below)")
        identity, text, data = _read(sub_path, where + f"subsystem '{name}': ", "subsystem file")
        if identity in stack:
            raise DiagramError(where + f"subsystem '{name}' includes itself ({sub_path})")
        sub_lines, table, src = text.splitlines(), "", sub_path
        stack = stack + (identity,)
    elif "diagram" in spec:
        key = spec.pop("diagram")
        if key not in subsystems:
            raise DiagramError(where + f"subsystem '{name}': no [subsystems.{key}] table "
                               f"(defined: {', '.join(sorted(subsystems)) or 'none'})")
        data, sub_lines, table, src = subsystems[key], lines, f"subsystems.{key}", path
        _expect(data, dict, loc, None, f"subsystems.{key}")
        identity = ("inline", id(data))       # the table itself, wherever it is named from
        if identity in stack:
            raise DiagramError(where + f"subsystem '{name}' includes itself ([subsystems.{key}])")
        stack = stack + (identity,)
    else:
        raise DiagramError(where + f"subsystem '{name}' needs 'file' or 'diagram'")
    if spec:
        raise DiagramError(where + f"subsystem '{name}': unknown key '{sorted(spec)[0]}' "
                           f"(use 'set' for inner parameters)")
    for key, value in settings.items():
        overrides.setdefault(full + "/" + key, value)
    inner = _build(data, src, sub_lines, overrides, stack, root, prefix=full + "/", table=table,
                   subsystems=subsystems)
    leftover = sorted(k for k in overrides if k.startswith(full + "/"))
    if leftover:
        raise DiagramError(where + f"subsystem '{name}': {leftover[0][len(full) + 1:]}: "
                           f"no such inner block parameter")
    try:
        return Subsystem(name, inner)
    except CosimError as exc:       # an inline subsystem's messages already name this file
        message = str(exc).removeprefix(f"{path}: ")
        raise DiagramError(where + message) from None


def _ssp_subsystem(name, spec, path, overrides, full, loc, stack, root):
    """A block `type = "SSP"` (or a Subsystem whose file is an .ssp): the archive's system,
    its connectors the ports; `set` gives FMU options and start values ("comp.name"). The
    file follows the rules of subsystem files (in the top folder or below, nesting, cycles)."""
    from .ssp.importer import load_ssp
    where = loc.at(f"blocks.{name}", None)
    settings = spec.pop("set", {})
    _expect(settings, dict, loc, f"blocks.{name}", "set")
    file = spec.pop("file", None)
    if not isinstance(file, str) or spec:
        key = sorted(spec)[0] if spec else "file"
        raise DiagramError(where + f"SSP block '{name}': " + (f"unknown key '{key}' (it takes 'file' "
                           f"and 'set')" if spec else "needs 'file', the .ssp archive"))
    for key, value in settings.items():
        overrides.setdefault(full + "/" + key, value)
    sub_path = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), file))
    real = os.path.realpath(sub_path)
    if os.path.commonpath([root, real]) != root:
        raise DiagramError(where + f"SSP block '{name}': file '{sub_path}' lies outside the "
                           f"diagram's folder {root} (subsystem files must lie in it or below)")
    try:
        inner = load_ssp(sub_path, overrides, prefix=full + "/", top=False, stack=stack)
    except CosimError as exc:
        raise DiagramError(where + f"SSP block '{name}': {exc}") from None
    leftover = sorted(k for k in overrides if k.startswith(full + "/"))
    if leftover:
        raise DiagramError(where + f"SSP block '{name}': {leftover[0][len(full) + 1:]}: no such "
                           f"component in the SSP")
    return Subsystem(name, inner)


def _expect(value, kind, loc, table, key):
    if not isinstance(value, kind):
        raise DiagramError(loc.at(table, key) + f"'{key}' must be a "
                           f"{'table' if kind is dict else 'list'}")


def _key_in(message, spec):
    match = re.search(r"parameter '(\w+)'", message)
    return match.group(1) if match and match.group(1) in spec else None


class _Locator:
    """Line numbers of tables and keys in the file text, for messages."""

    def __init__(self, path, lines, table):
        self.path, self.lines, self.table = path, lines, table
        self._quoted = None

    def _header(self, full):
        """The 1-based line of the header `[full]` (None: there is none)."""
        header = re.compile(r"^\s*\[\s*" + re.escape(full).replace(r"\.", r"\s*\.\s*") + r"\s*\]")
        return next((i + 1 for i, text in enumerate(self.lines) if header.match(text)), None)

    def at(self, table, key):
        full = ".".join(t for t in (self.table, table) if t)
        line = self._header(full) if full else None
        start = line or 0
        if key:
            pattern = re.compile(r"^\s*\"?" + re.escape(key) + r"\"?\s*=")
            for i in range(start, len(self.lines)):
                if i > start and self.lines[i].lstrip().startswith("[") and full:
                    break
                if pattern.match(self.lines[i]):
                    line = i + 1
                    break
        return f"{self.path}:{line}: " if line else f"{self.path}: "

    def in_table(self, table, text):
        """`path:line: ` of the first line holding `text` from the header of `table` on (the
        table's line if none does)."""
        full = ".".join(t for t in (self.table, table) if t)
        for i in range((self._header(full) or 1) - 1, len(self.lines)):
            if text in self.lines[i]:
                return f"{self.path}:{i + 1}: "
        return self.at(table, None)

    def line_of_text(self, text):
        if text:
            if self._quoted is None:         # strings in quotes, indexed once: linear in the file
                self._quoted = {}
                for i, line in enumerate(self.lines):
                    for double, single in _QUOTED.findall(line):
                        self._quoted.setdefault(double or single, i + 1)
            if text in self._quoted:
                return f"{self.path}:{self._quoted[text]}: "
            for i, line in enumerate(self.lines):
                if text in line:
                    return f"{self.path}:{i + 1}: "
        return f"{self.path}: "


_QUOTED = re.compile(r'"([^"\\]*)"|\'([^\']*)\'')
