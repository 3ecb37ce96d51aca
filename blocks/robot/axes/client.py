"""A small synchronous Modbus/TCP client of the axes (register map: registers.py).

One host cycle is one Modbus transaction (function 23, read/write multiple
registers): write the heartbeat and the three motor-angle set-points, read the
whole table back. Errors: a refused request raises ValueError (its attribute
modbus_code is the Modbus exception code); no answer within the timeout raises
TimeoutError; a lost or refused connection raises ConnectionError, after
`reconnect` attempts to reconnect and repeat the request.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np

from cosim.hil.device import exception_text
from cosim_blocks.robot.axes import registers as R


@dataclass(frozen=True)
class Measurement:
    """What the axes published at their last refresh (angles rad, speeds rad/s)."""
    time_ms: int
    update_count: int
    status: int
    command: int
    heartbeat: int
    qm_ref: np.ndarray
    qm: np.ndarray
    qmd: np.ndarray
    following_error: np.ndarray
    axis_status: tuple

    @property
    def time(self):
        """Controller time of the refresh, s."""
        return self.time_ms * 1e-3

    @property
    def enabled(self):
        return bool(self.status & R.ST_ENABLED)

    @property
    def fault(self):
        return bool(self.status & R.ST_FAULT)

    @property
    def in_position(self):
        return bool(self.status & R.ST_IN_POSITION)

    @property
    def watchdog_tripped(self):
        return bool(self.status & R.ST_WATCHDOG)

    @classmethod
    def from_words(cls, words):
        """Decode the whole table read from address 0."""
        v = R.decode_table(words)

        def axes(stem):
            return np.array([v[f"{stem}[{i}]"] for i in range(1, R.N_AXES + 1)])

        return cls(time_ms=v["TIME_MS"], update_count=v["UPDATE_COUNT"], status=v["STATUS"],
                   command=v["COMMAND"], heartbeat=v["HEARTBEAT"], qm_ref=axes("QM_REF"),
                   qm=axes("QM"), qmd=axes("QMD"), following_error=axes("FOLLOWING_ERROR"),
                   axis_status=tuple(int(s) for s in axes("AXIS_STATUS")))


class AxesClient:
    """Client of the axes at host:port. timeout (s) bounds connecting and each request;
    reconnect is how many times a failed request reconnects and is repeated. Error
    messages start with `prefix` ("hil: the axes at host:port: ")."""

    def __init__(self, host="127.0.0.1", port=5020, timeout=1.0, reconnect=0,
                 reconnect_delay=0.1, device_id=1):
        from pymodbus.client import ModbusTcpClient

        quiet = logging.getLogger("pymodbus")
        if quiet.level == logging.NOTSET:  # this client reports every failure itself
            quiet.setLevel(logging.CRITICAL)
        self.where = f"{host}:{port}"
        self.prefix = f"hil: the axes at {self.where}: "
        self.timeout = float(timeout)
        self.reconnect = int(reconnect)
        self.reconnect_delay = float(reconnect_delay)
        self.device_id = device_id
        self.heartbeat = 0
        self._client = ModbusTcpClient(host, port=port, timeout=self.timeout, retries=0,
                                       reconnect_delay=0)

    # -- connection -----------------------------------------------------------
    def connect(self):
        """Open the connection and continue the heartbeat from the axes' last value."""
        self._open()
        self.heartbeat = self.read().heartbeat

    def _open(self):
        if not self._client.connect():
            raise ConnectionError(f"{self.prefix}cannot connect (timeout {self.timeout:g} s)")

    def close(self):
        """Close the connection (idempotent)."""
        self._client.close()

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc):
        self.close()

    # -- requests ---------------------------------------------------------------
    def _request(self, what, call):
        """Run one request with the reconnect policy; return its response."""
        from pymodbus.exceptions import ConnectionException, ModbusIOException

        last = None
        for attempt in range(self.reconnect + 1):
            if attempt:
                self._client.close()
                time.sleep(self.reconnect_delay)
                try:
                    self._open()
                except ConnectionError as exc:
                    last = exc
                    continue
            try:
                response = call()
            except ConnectionException as exc:
                last = ConnectionError(f"{self.prefix}connection lost during {what}")
                last.__cause__ = exc
                continue
            except ModbusIOException as exc:
                if not self._client.connected:
                    last = ConnectionError(f"{self.prefix}connection lost during {what}")
                else:
                    last = TimeoutError(f"{self.prefix}no answer to {what} within "
                                        f"{self.timeout:g} s")
                last.__cause__ = exc
                continue
            if response.isError():
                code = getattr(response, "exception_code", 0)
                exc = ValueError(f"{self.prefix}refused {what}: {exception_text(code)}")
                exc.modbus_code = code
                raise exc
            return response
        raise last

    def read(self):
        """The whole table as a Measurement."""
        r = self._request("a read", lambda: self._client.read_holding_registers(
            0, count=R.N_REGISTERS, device_id=self.device_id))
        return Measurement.from_words(r.registers)

    def read_fresh(self, within_s=1.0, poll_s=0.002):
        """The first Measurement published after this call (raises TimeoutError)."""
        first = self.read().update_count
        deadline = time.monotonic() + within_s
        for _ in range(max(1, int(within_s / poll_s)) + 1):
            m = self.read()
            if m.update_count != first:
                return m
            if time.monotonic() > deadline:
                break
            time.sleep(poll_s)
        raise TimeoutError(f"{self.prefix}published nothing new within {within_s:g} s")

    def write(self, address, words):
        """Write raw registers from address (used for commands and by tests)."""
        words = [int(w) for w in words]
        self._request(f"a write at {address}", lambda: self._client.write_registers(
            address, words, device_id=self.device_id))

    def cycle(self, qm_ref):
        """One host cycle: advance the heartbeat, write set-points qm_ref (3, rad), read all."""
        qm_ref = np.asarray(qm_ref, dtype=float).reshape(R.N_AXES)
        self.heartbeat = (self.heartbeat + 1) & 0xFFFF
        words = [self.heartbeat]
        for q in qm_ref:
            words += R.encode_f32(q)
        r = self._request("a set-point write", lambda: self._client.readwrite_registers(
            read_address=0, read_count=R.N_REGISTERS, write_address=R.CYCLE_WRITE_START,
            values=words, device_id=self.device_id))
        return Measurement.from_words(r.registers)

    def beat(self):
        """Advance the heartbeat only."""
        self.heartbeat = (self.heartbeat + 1) & 0xFFFF
        self.write(R.BY_NAME["HEARTBEAT"].address, [self.heartbeat])

    def command(self, code):
        """Write a command code (registers.CMD_*)."""
        name = R.COMMANDS.get(code, str(code))
        self._request(f"the command {name}", lambda: self._client.write_register(
            R.BY_NAME["COMMAND"].address, int(code), device_id=self.device_id))

    def enable(self):
        self.command(R.CMD_ENABLE)

    def stop(self):
        self.command(R.CMD_STOP)

    def reset(self):
        self.command(R.CMD_RESET)
