"""A Modbus/TCP device's register map, as data: a TOML file (format: docs/hil.md).

The map declares the device's holding registers (0-based PDU addresses, a type, a
scaling `value = raw * scale + offset`, a unit), which of them are the HIL block's
inputs (written every cycle) and outputs (read every cycle), the heartbeat the host
advances every cycle, the watchdog, the status bits, the refresh counter and the
commands with the sequences the block runs (start, enable, stop, finish). A bad map
is refused with its file and line.
"""
import math
import re
import struct
import tomllib
from dataclasses import dataclass

from cosim.errors import DiagramError
from cosim.infiles import read_text

# type -> (16-bit words, struct code of one word or of the whole value, integer range)
TYPES = {"uint16": (1, "H", (0, 0xFFFF)), "int16": (1, "h", (-0x8000, 0x7FFF)),
         "uint32": (2, "I", (0, 0xFFFFFFFF)), "int32": (2, "i", (-0x80000000, 0x7FFFFFFF)),
         "float32": (2, "f", None), "bit": (1, "H", None), "coil": (1, None, None)}
WORD_ORDERS = ("big", "little")      # big: high word at the lower address ("ABCD")
SEQUENCES = ("start", "enable", "stop", "finish")
STATUS_BITS = ("enabled", "fault", "watchdog")
MAX_ADDRESS = 0xFFFF
MAX_MAP_BYTES = 2**20                # a register map file, at most (a FIFO was read for ever)
MAX_READ = 125                       # registers in one Modbus read
MAX_COILS = 2000                     # coils in one Modbus read


@dataclass(frozen=True)
class Register:
    """One value of the map: `width` words from `address`; value = raw * scale + offset."""
    name: str
    address: int
    type: str
    unit: str = ""
    access: str = "r"
    scale: float = 1.0
    offset: float = 0.0
    doc: str = ""
    line: int = 0
    bit: int | None = None          # type "bit": this bit (0 = least significant) of the word

    @property
    def width(self):
        return TYPES[self.type][0]

    @property
    def end(self):
        return self.address + self.width

    @property
    def coil(self):
        """A coil lives in Modbus's coil table (functions 1, 5, 15), not among the registers."""
        return self.type == "coil"


@dataclass(frozen=True)
class PortMap:
    """A block port and the registers of its elements, in order (`measured`: for an input,
    the output port that measures it, compared at the safe start)."""
    name: str
    registers: tuple
    unit: str
    doc: str = ""
    measured: str = ""


class RegisterMap:
    """A loaded map: registers by name, block ports, heartbeat, status, commands."""

    def __init__(self, path, name, device, word_order, registers, inputs, outputs, heartbeat, modulo,
                 watchdog, status, refresh, command, codes, sequences, start_tolerance):
        self.path, self.name, self.device, self.word_order = path, name, device, word_order
        self.registers = registers
        self.inputs, self.outputs = inputs, outputs
        self.heartbeat, self.modulo = heartbeat, modulo
        self.watchdog, self.status, self.refresh = watchdog, status, refresh
        self.command, self.codes, self.sequences = command, codes, sequences
        self.start_tolerance = start_tolerance
        words = [r for r in registers.values() if not r.coil]
        coils = [r for r in registers.values() if r.coil]
        self.read_start = min(r.address for r in words)
        self.read_end = max(r.end for r in words)
        self.coil_start = min((r.address for r in coils), default=0)
        self.coil_end = max((r.end for r in coils), default=0)
        # what the host writes every cycle: the heartbeat and every input element
        self.cycle_registers = [registers[heartbeat]] + [registers[n] for p in inputs for n in p.registers]

    def encode(self, register, value):
        """The words of one value (scaled to raw, in the map's word order); ValueError if the
        raw value does not fit the register's type."""
        width, code, limits = TYPES[register.type]
        if register.coil:
            return [bool(value)]
        raw = (float(value) - register.offset) / register.scale
        if limits is not None:
            if not math.isfinite(raw) or not limits[0] <= round(raw) <= limits[1]:
                raise ValueError(f"{register.name} = {value:g} {register.unit} does not fit a "
                                 f"{register.type} (scale {register.scale:g})")
            raw = round(raw)
        packed = struct.pack(">" + code, raw)
        words = list(struct.unpack(f">{width}H", packed))
        return words[::-1] if self.word_order == "little" else words

    def decode(self, register, words):
        """The scaled value of one register from its words."""
        width, code, _ = TYPES[register.type]
        if register.coil:
            return float(bool(words[0]))
        words = list(words[:width])
        if self.word_order == "little":
            words = words[::-1]
        raw = struct.unpack(">" + code, struct.pack(f">{width}H", *words))[0]
        if register.bit is not None:
            raw = raw >> register.bit & 1
        return raw * register.scale + register.offset

    def decode_table(self, words, coils=()):
        """{name: value} of every register from the words read from read_start (and the coils
        read from coil_start)."""
        out = {}
        for n, r in self.registers.items():
            base, values = (self.coil_start, coils) if r.coil else (self.read_start, words)
            out[n] = self.decode(r, values[r.address - base:r.end - base])
        return out

    def bit(self, values, name):
        """Status bit `name` (enabled, fault, watchdog, ...) of decoded values; False if not mapped."""
        if name not in self.status:
            return False
        return bool(int(values[self.status["register"]]) >> self.status[name] & 1)


class _Locator:
    """Line numbers of the tables and keys of a TOML text, for error messages."""

    _HEADER = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")
    _KEY = re.compile(r'^\s*(?:"([^"]+)"|([A-Za-z0-9_\-]+))\s*=')

    def __init__(self, path, text):
        self.path = path
        self.tables, self.keys = {}, {}
        table = ""
        for number, line in enumerate(text.splitlines(), 1):
            header = self._HEADER.match(line)
            if header:
                table = header.group(1).strip()
                self.tables.setdefault(table, number)
                continue
            key = self._KEY.match(line)
            if key:
                self.keys.setdefault((table, key.group(1) or key.group(2)), number)

    def line(self, table, key=None):
        if key is not None and (table, key) in self.keys:
            return self.keys[(table, key)]
        return self.tables.get(table, 1)

    def error(self, message, table="", key=None):
        return DiagramError(f"{self.path}:{self.line(table, key)}: {message}")


def load_map(path):
    """The RegisterMap of a TOML file; DiagramError naming the file and line of a fault."""
    path = str(path)
    text = read_text(path, MAX_MAP_BYTES, "register map", DiagramError)   # no FIFO, bounded
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DiagramError(f"{path}: not a valid TOML file ({exc})") from None
    loc = _Locator(path, text)
    return _build(data, loc, path)


def _table(data, name, loc, required=True):
    value = data.get(name)
    if value is None and not required:
        return {}
    if not isinstance(value, dict):
        what = "missing" if value is None else f"must be a table, got {value!r}"
        raise loc.error(f"[{name}] {what}", name)
    return value


def _build(data, loc, path):
    unknown = sorted(set(data) - {"name", "device", "word_order", "start_tolerance", "registers", "inputs",
                                  "outputs", "heartbeat", "watchdog", "status", "refresh", "commands"})
    if unknown:
        raise loc.error(f"unknown key '{unknown[0]}' in the register map", "", unknown[0])
    word_order = data.get("word_order", "big")
    if word_order not in WORD_ORDERS:
        raise loc.error(f"word_order must be 'big' (high word first) or 'little', got {word_order!r}",
                        "", "word_order")
    registers = _registers(_table(data, "registers", loc), loc)
    inputs = _ports(_table(data, "inputs", loc), "inputs", registers, loc, writable=True)
    outputs = _ports(_table(data, "outputs", loc), "outputs", registers, loc, writable=False)
    for p in inputs:
        if p.measured and p.measured not in {o.name for o in outputs}:
            raise loc.error(f"input '{p.name}': measured = '{p.measured}' is no output of the map",
                            "inputs", p.name)

    def register_of(table, key="register", writable=False, required=True):
        t = _table(data, table, loc, required)
        name = t.get(key)
        if name is None:
            if required:
                raise loc.error(f"[{table}] needs {key} = \"NAME\" (a register of [registers])", table)
            return None
        if name not in registers:
            raise loc.error(f"[{table}] {key} = '{name}': no such register", table, key)
        if writable and registers[name].access != "rw":
            raise loc.error(f"[{table}] {key} = '{name}' is read-only (access = \"rw\" to write it)", table, key)
        if registers[name].coil and table != "commands":
            raise loc.error(f"[{table}] {key} = '{name}' is a coil; it needs a register", table, key)
        return name

    if "heartbeat" not in data:
        raise loc.error("no [heartbeat]: the map must name the register the host advances every "
                        "cycle (the device's watchdog watches it)", "")
    heartbeat = register_of("heartbeat", writable=True)
    modulo = data["heartbeat"].get("modulo", 65536)
    if not isinstance(modulo, int) or modulo < 2:
        raise loc.error(f"[heartbeat] modulo must be an integer >= 2, got {modulo!r}", "heartbeat", "modulo")
    watchdog = register_of("watchdog", required=False)
    status = dict(_table(data, "status", loc))
    status["register"] = register_of("status")
    for bit in STATUS_BITS:
        if not isinstance(status.get(bit), int) or not 0 <= status[bit] < 16:
            raise loc.error(f"[status] {bit} must be a bit number 0..15", "status", bit)
    refresh = register_of("refresh", required=False)
    commands = _table(data, "commands", loc)
    command = register_of("commands", writable=True)
    codes = commands.get("codes")
    if not isinstance(codes, dict) or not all(isinstance(v, int) for v in codes.values()):
        raise loc.error("[commands] codes must be a table of command names and integer codes",
                        "commands", "codes")
    sequences = {}
    for name in SEQUENCES:
        steps = commands.get(name, [])
        if not isinstance(steps, list) or any(s not in codes for s in steps):
            raise loc.error(f"[commands] {name} must be a list of commands of codes "
                            f"({', '.join(codes)}), got {steps!r}", "commands", name)
        sequences[name] = list(steps)
    tolerance = data.get("start_tolerance", math.inf)
    if not isinstance(tolerance, (int, float)) or not tolerance >= 0:
        raise loc.error(f"start_tolerance must be a number >= 0, got {tolerance!r}", "", "start_tolerance")
    reg_map = RegisterMap(path, str(data.get("name", path)), str(data.get("device", "the device")), word_order, registers, inputs, outputs,
                          heartbeat, modulo, watchdog, status, refresh, command, codes, sequences,
                          float(tolerance))
    if reg_map.coil_end - reg_map.coil_start > MAX_COILS:
        raise loc.error(f"the coils span {reg_map.coil_end - reg_map.coil_start} addresses; one "
                        f"Modbus read takes at most {MAX_COILS}", "registers")
    if reg_map.read_end - reg_map.read_start > MAX_READ:
        raise loc.error(f"the registers span {reg_map.read_end - reg_map.read_start} addresses; one "
                        f"Modbus read takes at most {MAX_READ}", "registers")
    return reg_map


def _registers(table, loc):
    registers = {}
    for name, spec in table.items():
        where = f"register '{name}'"
        if not isinstance(spec, dict):
            raise loc.error(f"{where}: write {{address = A, type = \"T\"}}", "registers", name)
        extra = sorted(set(spec) - {"address", "type", "unit", "access", "scale", "offset", "doc", "bit"})
        if extra:
            raise loc.error(f"{where}: unknown key '{extra[0]}'", "registers", name)
        kind = spec.get("type")
        if kind not in TYPES:
            raise loc.error(f"{where}: unknown type {kind!r} (one of {', '.join(TYPES)})", "registers", name)
        address = spec.get("address")
        if not isinstance(address, int) or not 0 <= address <= MAX_ADDRESS - TYPES[kind][0] + 1:
            raise loc.error(f"{where}: address must be an integer in 0..{MAX_ADDRESS}, got {address!r}",
                            "registers", name)
        access = spec.get("access", "r")
        if access not in ("r", "rw"):
            raise loc.error(f"{where}: access must be \"r\" or \"rw\", got {access!r}", "registers", name)
        scale = spec.get("scale", 1.0)
        if not isinstance(scale, (int, float)) or scale == 0 or not math.isfinite(scale):
            raise loc.error(f"{where}: scale must be a finite number other than 0", "registers", name)
        bit = spec.get("bit")
        if (kind == "bit") != (bit is not None) or (bit is not None and not (isinstance(bit, int)
                                                                             and 0 <= bit < 16)):
            raise loc.error(f"{where}: a register of type \"bit\" needs bit = 0..15 (and only it)",
                            "registers", name)
        if kind == "bit" and access != "r":
            raise loc.error(f"{where}: a bit is read-only (write its whole word)", "registers", name)
        registers[name] = Register(name, address, kind, str(spec.get("unit", "")), access, float(scale),
                                   float(spec.get("offset", 0.0)), str(spec.get("doc", "")),
                                   loc.line("registers", name), bit)
    pairs = []
    for table in (False, True):              # the registers, then the coils: two address spaces
        words = sorted((r for r in registers.values() if r.bit is None and r.coil == table),
                       key=lambda r: r.address)
        pairs += list(zip(words, words[1:]))
    bits = {}
    for r in sorted((r for r in registers.values() if r.bit is not None), key=lambda r: r.line):
        if (r.address, r.bit) in bits:          # a bit may name part of a mapped word, not another bit
            pairs.append((bits[(r.address, r.bit)], r))
        bits[(r.address, r.bit)] = r
    for a, b in pairs:
        if b.address < a.end:
            first, second = sorted((a, b), key=lambda r: r.line)
            raise loc.error(f"register '{second.name}' (addresses {second.address}..{second.end - 1}"
                            f"{'' if second.bit is None else f', bit {second.bit}'}) overlaps "
                            f"'{first.name}' ({first.address}..{first.end - 1})", "registers", second.name)
    return registers


def _ports(table, section, registers, loc, writable):
    ports = []
    for name, spec in table.items():
        where = f"[{section}] {name}"
        if not isinstance(spec, dict) or not isinstance(spec.get("registers"), list) or not spec["registers"]:
            raise loc.error(f"{where}: write {{registers = [\"NAME\", ...]}}", section, name)
        for reg in spec["registers"]:
            if reg not in registers:
                raise loc.error(f"{where}: no register '{reg}'", section, name)
            if writable and registers[reg].access != "rw":
                raise loc.error(f"{where}: register '{reg}' is read-only", section, name)
        units = {registers[r].unit for r in spec["registers"]}
        if len(units) > 1:
            raise loc.error(f"{where}: its registers have different units ({', '.join(sorted(units))})",
                            section, name)
        ports.append(PortMap(name, tuple(spec["registers"]), units.pop() or None, str(spec.get("doc", "")),
                             str(spec.get("measured", ""))))
    return ports
