"""The `HIL` block: any Modbus/TCP device in the loop, described by a register map (regmap.py).

A sampled block at the communication rate; its inputs and outputs are the map's. The
first hit is a warm-up (the engine's first step, where numba compiles, may take long):
there the block compares the first set-points with the measured values (the safe start)
and refuses to go on beyond `start_tolerance`. At the second hit, t = 1/rate, it runs
the map's enable sequence and waits for the enabled bit; from then on each hit paces
simulation time to the wall clock (soft real time: it sleeps until the hit's wall time),
then in one Modbus transaction writes the inputs, advances the heartbeat and reads the
device back. At each hit the outputs are the values measured at the previous exchange.

Timing outputs: `period` (s, the measured time between exchanges), `late` (exchanges
that ended after the next hit's wall time) and `missed` (periods skipped after stalls).
After a stall the block resynchronizes: it exchanges at once and paces the next hits
from there (the periods missed are skipped, never sent back to back); a stall longer
than `max_stall` stops the device and fails. With `reconnect`, a lost connection is
reopened (the device may have restarted): start sequence, safe start, enable, go on.

A lost connection, a timeout, a refused write or a tripped watchdog stops the device
where it can and ends the run with one clear CosimError line (the engine keeps the data
recorded so far). finalize() runs the map's finish sequence and disconnects.
"""
import logging
import math
import time

import numpy as np

from cosim.block import Block, Discrete, Param
from cosim.errors import CosimError, ParameterError

log = logging.getLogger("cosim.hil")


class HIL(Block):
    """Hardware in the loop: a Modbus/TCP device with a register map (inputs written, outputs read)."""

    params = {
        "map": Param("", kind="path", doc="register map of the device (TOML, docs/hil.md)"),
        "host": Param("127.0.0.1", kind="str", doc="address of the device"),
        "port": Param(5020, kind="int", min=1, doc="Modbus/TCP port"),
        "rate": Param(100.0, unit="Hz", min=0.0, doc="communication rate (the sample rate)"),
        "timeout": Param(0.5, unit="s", min=0.0, doc="limit on connecting and on each exchange"),
        "reconnect": Param(0, kind="int", min=0, doc="attempts to reconnect after a lost connection"),
        "reconnect_delay": Param(0.2, unit="s", min=0.0, doc="wait before each reconnect attempt"),
        "settle_timeout": Param(2.0, unit="s", min=0.0,
                                doc="limit on waiting for the enabled device at the start"),
        "start_tolerance": Param(None, kind="any",
                                 doc="largest distance of the first set-points from the measured "
                                     "values (the inputs' unit; default: the map's)"),
        "max_stall": Param(1.0, unit="s", min=0.0,
                           doc="a stall of the host longer than this stops the device and fails"),
    }

    def setup(self):
        where = f"block '{self.name}' (HIL)"
        for key in ("rate", "timeout", "settle_timeout", "max_stall"):
            value = getattr(self, key)
            if not (value > 0 and math.isfinite(value)):
                unit = "Hz" if key == "rate" else "s"
                raise ParameterError(f"{where}, parameter '{key}': must be a finite number > 0 {unit}, "
                                     f"got {value}")
        if not 1 <= self.port <= 65535:
            raise ParameterError(f"{where}, parameter 'port': must be in 1..65535, got {self.port}")
        if not math.isfinite(self.reconnect_delay):
            raise ParameterError(f"{where}, parameter 'reconnect_delay': must be finite")
        if not self.map:
            raise ParameterError(f"{where}, parameter 'map': give the device's register map "
                                 f"(a TOML file, docs/hil.md)")
        from cosim.hil.regmap import load_map

        self.regmap = load_map(self.map)
        tolerance = self.regmap.start_tolerance if self.start_tolerance is None else self.start_tolerance
        if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)) or not tolerance >= 0:
            raise ParameterError(f"{where}, parameter 'start_tolerance': must be a number >= 0, "
                                 f"got {tolerance!r}")
        self.tolerance = float(tolerance)
        self.device_name = self.regmap.device
        for p in self.regmap.inputs:
            self.add_input(p.name, len(p.registers), p.unit, doc=p.doc)
        for p in self.regmap.outputs:
            self.add_output(p.name, len(p.registers), p.unit, feedthrough=False, doc=p.doc)
        self.add_output("period", 1, "s", feedthrough=False, doc="measured exchange period")
        self.add_output("late", 1, "1", feedthrough=False, doc="missed deadlines so far")
        self.add_output("missed", 1, "1", feedthrough=False, doc="periods skipped after stalls so far")
        self.sample_time = Discrete(1.0 / self.rate)
        self.client = None
        self._reset_timing()

    def _reset_timing(self):
        self._y = [np.zeros(len(p.registers)) for p in self.regmap.outputs]
        self._period = 0.0
        self._late = 0
        self._missed = 0
        self._wall0 = None
        self._hits = 0
        self._last_exchange = None
        self._lost = False
        self.periods = []

    def _where(self):
        return f"block '{self.name}' (HIL, {self.regmap.name} at {self.host}:{self.port})"

    # -- life cycle -----------------------------------------------------------------------
    def initialize(self, t0):
        from cosim.hil.device import Device

        self._reset_timing()
        self.client = Device(self.regmap, self.host, self.port, timeout=self.timeout)
        try:
            m = self._start()
        except (OSError, ValueError) as exc:
            reason = self._reason(exc)
            self._close()
            raise CosimError(f"{self._where()}: cannot reach {self.device_name}: {reason}") from None
        self._measured(m)

    def _start(self):
        """Connect, run the start sequence and return the first fresh reading."""
        self.client.connect()
        self.client.sequence("start")
        return self.client.read_fresh(within_s=self.settle_timeout)

    def _measured(self, m):
        self._y = [np.asarray(m.port(p), dtype=float) for p in self.regmap.outputs]

    def _safe_start(self, t, u, m):
        """Refuse to enable when a first set-point lies farther than the tolerance from its measurement."""
        outputs = {p.name: p for p in self.regmap.outputs}
        for p, value in zip(self.regmap.inputs, u):
            if not p.measured:
                continue
            measured = np.asarray(m.port(outputs[p.measured]), dtype=float)
            distance = np.abs(np.asarray(value, dtype=float) - measured)
            i = int(np.argmax(distance))
            if distance[i] > self.tolerance:
                unit = f" {p.unit}" if p.unit else ""
                self._fail(f"will not enable at t = {t:.6g} s: the set-point {p.name}[{i + 1}] = "
                           f"{value[i]:.6g}{unit} is {distance[i]:.4g}{unit} from the measured "
                           f"{p.measured}[{i + 1}] = {measured[i]:.6g}{unit} (start_tolerance "
                           f"{self.tolerance:g}{unit}); start the diagram where the device is: "
                           f"approach the first set-points with a joint move from the measured "
                           f"{p.measured} = {np.round(measured, 6).tolist()} first, or raise "
                           f"start_tolerance")

    def _enable(self, t):
        """Run the enable sequence and wait until the device reports it."""
        try:
            self.client.sequence("enable")
            m = self._wait_enabled()
        except (OSError, ValueError) as exc:
            self._fail(f"cannot enable {self.device_name} at t = {t:.6g} s: {self._reason(exc)}")
        self._measured(m)
        log.info("%s: enabled", self._where())

    def _wait_enabled(self):
        """The first published Reading showing the device enabled."""
        deadline = time.monotonic() + self.settle_timeout
        while True:
            m = self.client.read_fresh(within_s=self.settle_timeout)
            if m.enabled:
                return m
            if time.monotonic() > deadline:
                raise ValueError(f"{self.device_name} did not report enabled within "
                                 f"{self.settle_timeout:g} s (status {m.status:#06x})")

    def output(self, t, x, d, u):
        return (*self._y, np.array([self._period]), np.array([float(self._late)]),
                np.array([float(self._missed)]))

    def update(self, t, x, d, u):
        values = [np.asarray(v, dtype=float) for v in u]
        for p, v in zip(self.regmap.inputs, values):
            if not np.all(np.isfinite(v)):
                self._fail(f"set-point {p.name} = {v.tolist()} at t = {t:.6g} s is not finite")
        self._hits += 1
        if self._hits == 1:  # the warm-up interval: the device stays disabled
            self._safe_start(t, values, self._reading())
            return d
        if self._hits == 2:
            self._enable(t)
            self._wall0 = time.monotonic() - t
        period = self.sample_time.period
        now = time.monotonic()
        deadline = self._wall0 + t + period
        if now > deadline:
            self._resynchronize(t, now - (self._wall0 + t), period)
        target = self._wall0 + t
        if target > now:
            time.sleep(target - now)
        start = time.monotonic()
        if self._last_exchange is not None:
            self._period = start - self._last_exchange
            self.periods.append(self._period)
        self._last_exchange = start
        m = self._exchange(t, values)
        if time.monotonic() > deadline:
            self._late += 1
        self._measured(m)
        return d

    def _reading(self):
        try:
            return self.client.read()
        except (OSError, ValueError) as exc:
            self._fail(f"cannot read {self.device_name}: {self._reason(exc)}")

    def _resynchronize(self, t, lag, period):
        """After a stall of `lag` s: skip the missed periods (exchange now, pace from here) or fail."""
        if lag > self.max_stall:
            self._fail(f"the host stalled {lag:.3g} s at t = {t:.6g} s (max_stall {self.max_stall:g} s); "
                       f"{self.device_name} stopped")
        skipped = int(lag // period)
        self._missed += skipped
        self._wall0 += skipped * period
        log.warning("%s: the host stalled %.3g s at t = %.6g s; skipped %d periods", self._where(), lag,
                    t, skipped)

    def _exchange(self, t, values):
        """One cycle; with `reconnect`, a lost connection is reopened and the cycle repeated."""
        flat = np.concatenate(values) if values else np.zeros(0)
        for attempt in range(self.reconnect + 1):
            if attempt:
                log.warning("%s: lost at t = %.6g s (%s); reconnecting (%d of %d)", self._where(), t,
                            self._reason(lost), attempt, self.reconnect)
                if not self._reconnect(t, values):
                    continue
            try:
                return self.client.cycle(flat)
            except ValueError as exc:
                if getattr(exc, "modbus_code", None) is None:       # the value does not fit its register
                    self._fail(f"set-point at t = {t:.6g} s: {self._reason(exc)}")
                self._fail(self._refusal(t, values, exc))
            except OSError as exc:
                lost = exc
        self._lost = True
        self._fail(f"lost {self.device_name} at t = {t:.6g} s: {self._reason(lost)}")

    def _reconnect(self, t, values):
        """Reopen the connection and bring the device back (start, safe start, enable); True if
        it answers. The wall clock then restarts here: the time lost counts as missed periods."""
        lost_at = time.monotonic()
        time.sleep(self.reconnect_delay)
        try:
            m = self._start()
        except (OSError, ValueError):
            return False
        self._safe_start(t, values, m)
        self._enable(t)
        self._missed += int((time.monotonic() - lost_at) // self.sample_time.period)
        self._wall0 = time.monotonic() - t
        log.warning("%s: reconnected at t = %.6g s", self._where(), t)
        return True

    def _refusal(self, t, values, exc):
        """Why the device refused the set-points: a bad value, or its state."""
        from cosim.hil.device import exception_text

        code = getattr(exc, "modbus_code", 0)
        state = ""
        try:
            m = self.client.read()
            if m.watchdog_tripped:
                state = "; the watchdog has tripped (the heartbeat stalled too long): stopped"
            elif m.fault:
                state = f"; it reports a fault (status {m.status:#06x})"
            elif not m.enabled:
                state = "; it is not enabled (reset by another host?)"
        except (OSError, ValueError):
            pass
        shown = ", ".join(f"{p.name} = {np.round(v, 6).tolist()}{' ' + p.unit if p.unit else ''}"
                          for p, v in zip(self.regmap.inputs, values))
        return f"{self.device_name} refused set-point {shown} at t = {t:.6g} s, {exception_text(code)}{state}"

    def _fail(self, message):
        """Stop the device where possible, then end the run with one clear line."""
        self._stop_device()
        raise CosimError(f"{self._where()}: {message}")

    def _stop_device(self):
        if self.client is None or self._lost:
            return
        try:
            self.client.sequence("stop")
        except (OSError, ValueError) as exc:
            log.warning("%s: could not stop %s: %s", self._where(), self.device_name, self._reason(exc))

    def finalize(self):
        if self.client is None:
            return
        if not self._lost:  # after a lost connection _fail has tried to stop it already
            try:
                self.client.sequence("finish")
            except (OSError, ValueError) as exc:
                log.warning("%s: could not stop %s at the end: %s", self._where(), self.device_name,
                            self._reason(exc))
        self._close()

    def _close(self):
        if self.client is not None:
            self.client.close()
            self.client = None

    def _reason(self, exc):
        """A client error's message without the client's prefix (the block names the device)."""
        text = str(exc)
        prefix = self.client.prefix if self.client is not None else ""
        return text[len(prefix):] if prefix and text.startswith(prefix) else text

    # -- timing summary -----------------------------------------------------------------
    def timing(self):
        """Exchange periods of the last run: dict of count, median, p99, max (s), late and missed."""
        p = np.asarray(self.periods)
        if p.size == 0:
            return {"count": 0, "late": self._late, "missed": self._missed}
        return {"count": int(p.size), "median": float(np.median(p)), "p99": float(np.percentile(p, 99)),
                "max": float(p.max()), "late": self._late, "missed": self._missed}
