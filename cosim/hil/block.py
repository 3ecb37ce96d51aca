"""The `HIL` block: the robot's three NI 9514 axes in the loop, over Modbus/TCP.

A sampled block at the communication rate. initialize() connects and resets
the axes (brakes on). The first sample interval is a warm-up (the engine's
first step, where numba compiles, may take long): the axes are enabled at the
second hit, t = 1/rate, and from then on each hit's update paces simulation
time to the wall clock (soft real time: it sleeps until the hit's wall time),
then in one Modbus transaction writes the set-points qm_ref, advances the
heartbeat and reads the axes back. At each hit the outputs are the angles
measured at the previous exchange. Outputs `period` (s, the measured time
between exchanges) and `late` (missed deadlines so far: exchanges that ended
after the next hit's wall time) record the loop's timing in the result.

A lost connection, a timeout, a refused set-point or a tripped watchdog stops
the axes where it can and ends the run with one clear CosimError line (the
engine keeps the data recorded so far). finalize() stops the axes, resets them
(brakes on) and disconnects. The register map: docs/hil.md.
"""

import logging
import time

import numpy as np

from cosim.block import Block, Discrete, Param
from cosim.errors import CosimError, ParameterError

log = logging.getLogger("cosim.hil")


class HIL(Block):
    """Hardware in the loop: the NI 9514 axes over Modbus/TCP (qm_ref out, qm and qmd in).

    Set-points qm_ref and measured angles qm are motor angles (rad), speeds qmd rad/s."""

    params = {
        "host": Param("127.0.0.1", kind="str", doc="address of the axes' controller"),
        "port": Param(5020, kind="int", min=1, doc="Modbus/TCP port"),
        "rate": Param(100.0, unit="Hz", min=0.0, doc="communication rate (the sample rate)"),
        "timeout": Param(0.5, unit="s", min=0.0, doc="limit on connecting and on each exchange"),
        "reconnect": Param(0, kind="int", min=0, doc="reconnect attempts after a lost connection"),
        "settle_timeout": Param(2.0, unit="s", min=0.0,
                                doc="limit on waiting for the enabled axes at the start"),
    }

    def setup(self):
        where = f"block '{self.name}' (HIL)"
        if not self.rate > 0:
            raise ParameterError(f"{where}, parameter 'rate': must be > 0 Hz, got {self.rate}")
        if not self.timeout > 0:
            raise ParameterError(f"{where}, parameter 'timeout': must be > 0 s, got {self.timeout}")
        if not 1 <= self.port <= 65535:
            raise ParameterError(f"{where}, parameter 'port': must be in 1..65535, got {self.port}")
        self.add_input("qm_ref", 3, "rad", doc="motor-angle set-points")
        self.add_output("qm", 3, "rad", feedthrough=False, doc="measured motor angles")
        self.add_output("qmd", 3, "rad/s", feedthrough=False, doc="measured motor speeds")
        self.add_output("period", 1, "s", feedthrough=False, doc="measured exchange period")
        self.add_output("late", 1, "1", feedthrough=False, doc="missed deadlines so far")
        self.sample_time = Discrete(1.0 / self.rate)
        self.client = None
        self.periods = []
        self._reset_timing()

    def _reset_timing(self):
        self._qm = np.zeros(3)
        self._qmd = np.zeros(3)
        self._period = 0.0
        self._late = 0
        self._wall0 = None
        self._hits = 0
        self._last_exchange = None
        self._lost = False
        self.periods = []

    def _where(self):
        return f"block '{self.name}' (HIL, axes at {self.host}:{self.port})"

    # -- life cycle -----------------------------------------------------------------------
    def initialize(self, t0):
        from cosim.hil.client import AxesClient

        self._reset_timing()
        self.client = AxesClient(self.host, self.port, timeout=self.timeout,
                                 reconnect=self.reconnect)
        try:
            self.client.connect()
            self.client.reset()
            m = self.client.read_fresh(within_s=self.settle_timeout)
        except (OSError, ValueError) as exc:
            reason = self._reason(exc)
            self._close()
            raise CosimError(f"{self._where()}: cannot reach the axes: {reason}") from None
        self._qm, self._qmd = m.qm, m.qmd

    def _enable(self, t):
        """Enable the axes (at the second hit) and wait until they report it."""
        try:
            self.client.enable()
            m = self._wait_enabled()
        except (OSError, ValueError) as exc:
            self._fail(f"cannot enable the axes at t = {t:.6g} s: {self._reason(exc)}")
        self._qm, self._qmd = m.qm, m.qmd
        log.info("%s: axes enabled at qm = %s rad", self._where(), np.round(m.qm, 4).tolist())

    def _wait_enabled(self):
        """The first published Measurement showing the axes enabled."""
        deadline = time.monotonic() + self.settle_timeout
        m = None
        for _ in range(1000):
            m = self.client.read_fresh(within_s=self.settle_timeout)
            if m.enabled or time.monotonic() > deadline:
                break
        if not m.enabled:
            raise ValueError(f"the axes did not report enabled within {self.settle_timeout:g} s "
                             f"(status {m.status:#06x})")
        return m

    def output(self, t, x, d, u):
        return (self._qm, self._qmd, np.array([self._period]), np.array([float(self._late)]))

    def update(self, t, x, d, u):
        qm_ref = np.asarray(u[0], dtype=float)
        if not np.all(np.isfinite(qm_ref)):
            self._fail(f"set-point qm_ref = {qm_ref.tolist()} at t = {t:.6g} s is not finite")
        self._hits += 1
        if self._hits == 1:  # the warm-up interval: the axes stay braked
            return d
        if self._hits == 2:
            self._enable(t)
            self._wall0 = time.monotonic() - t
        now = time.monotonic()
        target = self._wall0 + t
        if target > now:
            time.sleep(target - now)
        start = time.monotonic()
        if self._last_exchange is not None:
            self._period = start - self._last_exchange
            self.periods.append(self._period)
        self._last_exchange = start
        try:
            m = self.client.cycle(qm_ref)
        except ValueError as exc:
            self._fail(self._refusal(t, qm_ref, exc))
        except OSError as exc:
            self._lost = True
            self._fail(f"lost the axes at t = {t:.6g} s: {self._reason(exc)}")
        if time.monotonic() > target + self.sample_time.period:
            self._late += 1
        self._qm, self._qmd = m.qm, m.qmd
        return d

    def _refusal(self, t, qm_ref, exc):
        """Why the axes refused the set-points: a bad value, or their state."""
        from cosim.hil.client import exception_text

        code = getattr(exc, "modbus_code", 0)
        state = ""
        try:
            m = self.client.read()
            if m.watchdog_tripped:
                state = (": their watchdog has tripped (the heartbeat stalled too long); "
                         "axes stopped")
            elif m.fault:
                state = f": they report a fault (status {m.status:#06x})"
            elif not m.enabled:
                state = ": they are not enabled (reset by another host?)"
        except (OSError, ValueError):
            pass
        return (f"the axes refused set-point qm_ref = {np.round(qm_ref, 6).tolist()} rad at "
                f"t = {t:.6g} s, {exception_text(code)}{state}")

    def _fail(self, message):
        """Stop the axes where possible, then end the run with one clear line."""
        self._stop_axes()
        raise CosimError(f"{self._where()}: {message}")

    def _stop_axes(self):
        if self.client is None:
            return
        try:
            self.client.stop()
        except (OSError, ValueError) as exc:
            log.warning("%s: could not stop the axes: %s", self._where(), self._reason(exc))

    def finalize(self):
        if self.client is None:
            return
        if self._lost:  # _fail has tried to stop them already
            self._close()
            return
        try:
            self.client.stop()
            self.client.reset()
        except (OSError, ValueError) as exc:
            log.warning("%s: could not stop the axes at the end: %s", self._where(),
                        self._reason(exc))
        self._close()

    def _close(self):
        if self.client is not None:
            self.client.close()
            self.client = None

    def _reason(self, exc):
        """A client error's message without the client's prefix (the block names the axes)."""
        text = str(exc)
        prefix = self.client.prefix if self.client is not None else ""
        return text[len(prefix):] if prefix and text.startswith(prefix) else text

    # -- timing summary -----------------------------------------------------------------
    def timing(self):
        """Exchange periods of the last run: dict of count, median, p99, max (s) and late."""
        p = np.asarray(self.periods)
        if p.size == 0:
            return {"count": 0, "late": self._late}
        return {"count": int(p.size), "median": float(np.median(p)),
                "p99": float(np.percentile(p, 99)), "max": float(p.max()), "late": self._late}
