"""The Modbus register map of the emulated NI cRIO-9022 with three NI 9514 axes.

The map is data, ni_axes.toml (the HIL block reads the same file; docs/hil.md shows it
as a table); this module gives it to the emulator and its tests as constants. All values
live in one table of 16-bit holding registers (function codes 3, 6, 16, 22, 23; function
code 4 reads the same table). Reads return the snapshot the controller published at its
last refresh (read/write values included). Addresses are the 0-based addresses of the
Modbus PDU. A float32 or uint32 occupies two registers in big-endian word order: the HIGH
word at the lower address, each word itself big-endian on the wire (the "ABCD" order,
pymodbus ``word_order="big"``).
"""

import struct
from dataclasses import dataclass

from cosim.hil.regmap import load_map

from . import NI_AXES_MAP

MAP = load_map(NI_AXES_MAP)

N_AXES = 3
MAP_VERSION = 1

# Commands written to COMMAND.
CMD_NONE = 0
CMD_ENABLE = MAP.codes["enable"]
CMD_STOP = MAP.codes["stop"]
CMD_RESET = MAP.codes["reset"]
COMMANDS = {CMD_NONE: "none", CMD_ENABLE: "enable", CMD_STOP: "stop", CMD_RESET: "reset"}

# Bits of STATUS (controller) and of each axis' status.
ST_ENABLED = 1 << MAP.status["enabled"]
ST_FAULT = 1 << MAP.status["fault"]
ST_IN_POSITION = 1 << MAP.status["in_position"]
ST_WATCHDOG = 1 << MAP.status["watchdog"]
ST_MOVING = 1 << MAP.status["moving"]

WIDTH = {"u16": 1, "u32": 2, "f32": 2}
_SHORT = {"uint16": "u16", "uint32": "u32", "float32": "f32"}


@dataclass(frozen=True)
class Register:
    """One value of the map: first address, type, unit, access ("R" or "RW")."""
    name: str
    address: int
    type: str
    unit: str
    access: str
    doc: str

    @property
    def width(self):
        """Number of 16-bit registers the value occupies."""
        return WIDTH[self.type]

    @property
    def end(self):
        """One past the last address."""
        return self.address + self.width


def _build():
    return tuple(Register(r.name, r.address, _SHORT[r.type], r.unit, r.access.upper(), r.doc)
                 for r in sorted(MAP.registers.values(), key=lambda r: r.address))


REGISTERS = _build()
BY_NAME = {r.name: r for r in REGISTERS}
N_REGISTERS = REGISTERS[-1].end
WRITE_START = BY_NAME["COMMAND"].address
WRITE_END = BY_NAME[f"QM_REF[{N_AXES}]"].end
# The block a host writes every cycle: heartbeat then the three set-points.
CYCLE_WRITE_START = BY_NAME["HEARTBEAT"].address


def encode_f32(value):
    """Two registers [high word, low word] of an IEEE-754 float32."""
    hi, lo = struct.unpack(">HH", struct.pack(">f", value))
    return [hi, lo]


def decode_f32(words):
    """The float of two registers [high word, low word]."""
    return struct.unpack(">f", struct.pack(">HH", words[0], words[1]))[0]


def encode_u32(value):
    """Two registers [high word, low word] of an unsigned 32-bit integer."""
    return [(value >> 16) & 0xFFFF, value & 0xFFFF]


def decode_u32(words):
    """The unsigned 32-bit integer of two registers [high word, low word]."""
    return (words[0] << 16) | words[1]


def encode(register, value):
    """The registers of one value of the map."""
    if register.type == "f32":
        return encode_f32(value)
    if register.type == "u32":
        return encode_u32(int(value))
    return [int(value) & 0xFFFF]


def decode(register, words):
    """The value of one register of the map from its words."""
    if register.type == "f32":
        return decode_f32(words)
    if register.type == "u32":
        return decode_u32(words)
    return int(words[0])


def decode_table(words):
    """Dict name -> value of every register wholly inside words read from address 0."""
    return {r.name: decode(r, words[r.address:r.end]) for r in REGISTERS if r.end <= len(words)}
