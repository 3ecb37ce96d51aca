"""A synchronous Modbus/TCP client of any device described by a register map (regmap.py).

One host cycle is one transaction where the map allows it (function 23: write the
heartbeat and the inputs, read the whole map back). Errors: a refused request raises
ValueError (attribute modbus_code: the Modbus exception code); no answer within the
timeout raises TimeoutError; a lost or refused connection raises ConnectionError.
Reconnecting is the caller's decision (the HIL block's `reconnect`).
"""
import logging
import time

EXCEPTION_NAMES = {1: "illegal function", 2: "illegal data address", 3: "illegal data value",
                   4: "server device failure", 6: "server device busy"}


def exception_text(code):
    """'Modbus exception 3 (illegal data value)'."""
    return f"Modbus exception {code} ({EXCEPTION_NAMES.get(code, 'unknown')})"


class Reading(dict):
    """Decoded values of one read, by register name (scaled, in the registers' units)."""

    def __init__(self, regmap, values):
        super().__init__(values)
        self.regmap = regmap

    def port(self, port):
        """The values of a PortMap's registers, in order."""
        return [self[name] for name in port.registers]

    @property
    def enabled(self):
        return self.regmap.bit(self, "enabled")

    @property
    def fault(self):
        return self.regmap.bit(self, "fault")

    @property
    def watchdog_tripped(self):
        return self.regmap.bit(self, "watchdog")

    @property
    def status(self):
        return int(self[self.regmap.status["register"]])


class Device:
    """Client of the device at host:port with register map `regmap`; timeout (s) bounds
    connecting and each request. Error messages start with `prefix`."""

    def __init__(self, regmap, host="127.0.0.1", port=502, timeout=1.0, device_id=1):
        from pymodbus.client import ModbusTcpClient

        quiet = logging.getLogger("pymodbus")
        if quiet.level == logging.NOTSET:  # this client reports every failure itself
            quiet.setLevel(logging.CRITICAL)
        self.regmap = regmap
        self.prefix = f"hil: the device at {host}:{port}: "
        self.timeout = float(timeout)
        self.device_id = device_id
        self.heartbeat = 0
        self._client = ModbusTcpClient(host, port=port, timeout=self.timeout, retries=0,
                                       reconnect_delay=0)
        cycle = sorted((r for r in regmap.cycle_registers if not r.coil), key=lambda r: r.address)
        self._one_block = all(a.end == b.address for a, b in zip(cycle, cycle[1:]))
        self._coils = regmap.coil_end > regmap.coil_start

    def connect(self):
        """Open the connection and continue the heartbeat from the device's last value."""
        self._client.close()
        if not self._client.connect():
            raise ConnectionError(f"{self.prefix}cannot connect (timeout {self.timeout:g} s)")
        self.heartbeat = int(self.read()[self.regmap.heartbeat])

    def close(self):
        self._client.close()

    def _request(self, what, call):
        from pymodbus.exceptions import ConnectionException, ModbusIOException

        try:
            response = call()
        except ConnectionException as exc:
            raise ConnectionError(f"{self.prefix}connection lost during {what}") from exc
        except ModbusIOException as exc:
            if not self._client.connected:
                raise ConnectionError(f"{self.prefix}connection lost during {what}") from exc
            raise TimeoutError(f"{self.prefix}no answer to {what} within {self.timeout:g} s") from exc
        if response.isError():
            code = getattr(response, "exception_code", 0)
            exc = ValueError(f"{self.prefix}refused {what}: {exception_text(code)}")
            exc.modbus_code = code
            raise exc
        return response

    def read(self, words=None):
        """Every register (and coil) of the map, decoded; `words`: the registers already read."""
        m = self.regmap
        if words is None:
            words = self._request("a read", lambda: self._client.read_holding_registers(
                m.read_start, count=m.read_end - m.read_start, device_id=self.device_id)).registers
        coils = []
        if self._coils:
            coils = self._request("a read of the coils", lambda: self._client.read_coils(
                m.coil_start, count=m.coil_end - m.coil_start, device_id=self.device_id)).bits
        return Reading(m, m.decode_table(words, coils))

    def read_fresh(self, within_s=1.0, poll_s=0.002):
        """The first Reading published after this call (by the map's refresh counter; without
        one, the next read). Raises TimeoutError."""
        counter = self.regmap.refresh
        first = self.read()
        if counter is None:
            return first
        deadline = time.monotonic() + within_s
        while True:
            m = self.read()
            if m[counter] != first[counter]:
                return m
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.prefix}published nothing new within {within_s:g} s")
            time.sleep(poll_s)

    def cycle(self, values):
        """One host cycle: advance the heartbeat, write the inputs' elements `values` (in the
        map's order, in their units), read the map back. ValueError for a value the
        registers cannot hold (nothing is written then)."""
        m = self.regmap
        beat = (self.heartbeat + 1) % m.modulo
        words, coils = {}, []
        for reg, value in zip(m.cycle_registers, [beat, *values]):
            encoded = m.encode(reg, value)             # all checked before anything is written
            if reg.coil:
                coils.append((reg.address, encoded[0]))
            for k, w in enumerate(encoded if not reg.coil else ()):
                words[reg.address + k] = w
        for address, bit in coils:
            self._request("a set-point write", lambda: self._client.write_coil(
                address, bit, device_id=self.device_id))
        start = min(words)
        if self._one_block:
            payload = [words[a] for a in range(start, start + len(words))]
            r = self._request("a set-point write", lambda: self._client.readwrite_registers(
                read_address=m.read_start, read_count=m.read_end - m.read_start, write_address=start,
                values=payload, device_id=self.device_id))
            self.heartbeat = beat
            return self.read(r.registers)
        for reg in m.cycle_registers:
            if not reg.coil:
                self._write(reg.address, [words[reg.address + k] for k in range(reg.width)],
                            "a set-point write")
        self.heartbeat = beat
        return self.read()

    def _write(self, address, words, what):
        self._request(what, lambda: self._client.write_registers(address, words, device_id=self.device_id))

    def command(self, name):
        """Write command `name` (one of the map's codes)."""
        m = self.regmap
        reg = m.registers[m.command]
        if reg.coil:
            self._request(f"the command {name}", lambda: self._client.write_coil(
                reg.address, bool(m.codes[name]), device_id=self.device_id))
            return
        self._write(reg.address, m.encode(reg, m.codes[name]), f"the command {name}")

    def sequence(self, name):
        """Run the map's command sequence `name` (start, enable, stop, finish)."""
        for command in self.regmap.sequences[name]:
            self.command(command)
