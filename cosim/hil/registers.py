"""The Modbus register map of the emulated NI cRIO-9022 with three NI 9514 axes.

All values live in one table of 16-bit holding registers (function codes 3, 6,
16, 22, 23; function code 4 reads the same table). Reads return the snapshot
the controller published at its last refresh (read/write values included). Addresses are the 0-based
addresses of the Modbus PDU. A float32 or uint32 occupies two registers in
big-endian word order: the HIGH word at the lower address, each word itself
big-endian on the wire (the "ABCD" order, pymodbus ``word_order="big"``).

The map is data (``REGISTERS``); docs/hil.md shows it as a table.
"""

import struct
from dataclasses import dataclass

N_AXES = 3
MAP_VERSION = 1

# Commands written to COMMAND.
CMD_NONE = 0
CMD_ENABLE = 1
CMD_STOP = 2
CMD_RESET = 3
COMMANDS = {CMD_NONE: "none", CMD_ENABLE: "enable", CMD_STOP: "stop", CMD_RESET: "reset"}

# Bits of STATUS (controller) and of each axis' status.
ST_ENABLED = 1 << 0
ST_FAULT = 1 << 1
ST_IN_POSITION = 1 << 2
ST_WATCHDOG = 1 << 3
ST_MOVING = 1 << 4

WIDTH = {"u16": 1, "u32": 2, "f32": 2}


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
    regs = []
    at = 0

    def add(name, type_, unit, access, doc):
        nonlocal at
        regs.append(Register(name, at, type_, unit, access, doc))
        at += WIDTH[type_]

    add("MAP_VERSION", "u16", "1", "R", f"version of this register map ({MAP_VERSION})")
    add("STATUS", "u16", "1", "R", "controller status bits: enabled (all axes), fault "
        "(any axis), in position (all axes), watchdog tripped, moving (any axis)")
    add("WATCHDOG_MS", "u16", "ms", "R", "watchdog timeout: the longest the heartbeat may stall")
    add("UPDATE_COUNT", "u16", "1", "R", "count of host-visible refreshes, modulo 65536")
    add("TIME_MS", "u32", "ms", "R", "controller time at the last refresh")
    add("COMMAND", "u16", "1", "RW", "write 1 enable, 2 stop, 3 reset; reads the last "
        "accepted command")
    add("HEARTBEAT", "u16", "1", "RW", "the host writes a new value every cycle (previous + 1 "
        "modulo 65536); reads the last accepted value")
    for i in range(1, N_AXES + 1):
        add(f"QM_REF[{i}]", "f32", "rad", "RW", f"motor-angle set-point of axis {i}")
    for i in range(1, N_AXES + 1):
        add(f"QM[{i}]", "f32", "rad", "R", f"measured motor angle of axis {i}")
        add(f"QMD[{i}]", "f32", "rad/s", "R", f"measured motor speed of axis {i}")
        add(f"FOLLOWING_ERROR[{i}]", "f32", "rad", "R",
            f"profile position minus measured motor angle of axis {i}")
        add(f"AXIS_STATUS[{i}]", "u16", "1", "R", f"status bits of axis {i}")
    return tuple(regs)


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
