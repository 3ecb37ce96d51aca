"""A simulated one-axis drive served over Modbus/TCP by pymodbus, in a thread of the test
process (register map: maps/drive.toml). The position follows the target as a first-order
lag (time constant TAU) while enabled; a watchdog disables it when the heartbeat stalls."""
import asyncio
import struct
import threading
import time

TAU = 0.05              # s
WATCHDOG_S = 0.5
BASE = 100              # address of STATUS_WORD
ENABLED, FAULT, WATCHDOG = 1 << 8, 1 << 9, 1 << 10


def _words(code, value):
    """Little word order: the low word at the lower address."""
    return list(struct.unpack(">2H", struct.pack(">" + code, value)))[::-1]


class Drive:
    """State of the drive, advanced on every access from the wall clock."""

    def __init__(self, x0=0.0, heartbeat=250):
        self.x, self.v, self.target = x0, 0.0, x0
        self.enabled = self.fault = self.tripped = False
        self.heartbeat, self.beat_at = heartbeat, time.monotonic()
        self.counter, self.last = 0, time.monotonic()
        self.commands, self.refused = [], 0
        self.fan = False                  # coil 0, written by the host; coil 1: beyond 8 mm

    def advance(self):
        now = time.monotonic()
        dt, self.last = now - self.last, now
        if self.enabled:
            if now - self.beat_at > WATCHDOG_S:
                self.enabled, self.fault, self.tripped = False, True, True
            else:
                old = self.x
                self.x = self.target + (self.x - self.target) * pow(2.718281828, -dt / TAU)
                self.v = (self.x - old) / dt if dt > 0 else 0.0
        self.counter = (self.counter + 1) & 0xFFFF

    def table(self):
        status = (ENABLED if self.enabled else 0) | (FAULT if self.fault else 0) | (WATCHDOG if self.tripped else 0)
        return ([status, self.commands[-1] if self.commands else 0, self.heartbeat]
                + _words("i", round(self.target * 1e6)) + _words("i", round(self.x * 1e6))
                + [struct.unpack(">H", struct.pack(">h", round(self.v * 1e4)))[0], 200, self.counter])

    def write(self, address, words):
        """Apply a write; an exception code (4: not enabled, 3: bad value) or None."""
        values = dict(zip(range(address, address + len(words)), words))
        if 101 in values:
            code = values[101]
            if code not in (6, 15, 2, 128):
                return 3
            self.commands.append(code)
            if code == 128:
                self.fault = self.tripped = False
            elif code == 6:
                self.enabled = False
            elif code == 15:
                if self.fault:
                    return 4
                self.enabled, self.target, self.beat_at = True, self.x, time.monotonic()
            elif code == 2:
                self.target = self.x
        if 102 in values:
            if values[102] > 255:
                return 3
            if values[102] != self.heartbeat:
                self.heartbeat, self.beat_at = values[102], time.monotonic()
        if 103 in values or 104 in values:
            if not self.enabled:
                self.refused += 1
                return 4
            lo, hi = values[103], values[104]
            self.target = struct.unpack(">i", struct.pack(">2H", hi, lo))[0] * 1e-6
        return None


class DriveServer:
    """The drive on a loopback port, served from a background thread until stop()."""

    def __init__(self, port, drive=None):
        self.port, self.drive = port, drive or Drive()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._serve()), daemon=True)
        self._thread.start()
        if not self._ready.wait(10):
            raise RuntimeError("the drive server did not start")

    async def _serve(self):
        from pymodbus.constants import ExcCodes
        from pymodbus.server import ModbusTcpServer
        from pymodbus.simulator import DataType, SimData, SimDevice

        drive = self.drive

        async def on_access(function_code, start_address, address, count, registers, set_values):
            drive.advance()
            if function_code in (1, 5, 15):                 # the coils, packed in one word
                if set_values is not None and address == 0:
                    drive.fan = bool(set_values[0])
                registers[0] = int(drive.fan) | int(drive.x > 0.008) << 1
                return None
            if set_values is not None:
                code = drive.write(address, [int(v) for v in set_values])
                if code:
                    return ExcCodes(code)
            registers[:10] = drive.table()
            return None

        def block(address, count, kind):
            return [SimData(address, count=count, values=0, datatype=kind)]

        # separate tables (coils, discrete inputs, holding and input registers), as the map has coils
        device = SimDevice(id=0, simdata=(block(0, 2, DataType.BITS), block(0, 1, DataType.BITS),
                                          block(BASE, 10, DataType.REGISTERS), block(0, 1, DataType.REGISTERS)),
                           action=on_access)
        server = ModbusTcpServer(device, address=("127.0.0.1", self.port))
        self._loop, self._stop = asyncio.get_running_loop(), asyncio.Event()
        await server.serve_forever(background=True)
        self._ready.set()
        await self._stop.wait()
        await server.shutdown()

    def stop(self):
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=5)
