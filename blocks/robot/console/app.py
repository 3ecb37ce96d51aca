"""The robot's operator console: the seed's LabVIEW front panel (5.1, 5.4, 6.3, 7) as a web page.

`RobotConsole` runs a console diagram (diagrams/console.toml: the simulated robot, or
diagrams/console_hil.toml: the NI axes over Modbus/TCP) as a live session, with the
operator's modes (operator.py) on its `OperatorReference` block, the joint controller's
gains editable while it runs (simulation), and, on the axes, a second Modbus connection
that polls their status and sends the emergency stop at once, outside the control loop.
After an emergency stop on the axes the control loop ends (the axes are stopped and
braked); a reset starts it again from the measured position, appending to the same
recording.
"""
import logging
import os
import threading
import time
from pathlib import Path

import numpy as np

import cosim
from cosim.errors import CosimError, ParameterError
from cosim.live import LiveSession
from cosim.live.server import LiveServer
from cosim.live.view import diagram_svg

from cosim_blocks.robot.kinematics import LINK_LENGTHS

from .operator import Operator, Refused
from .reference import OperatorReference

log = logging.getLogger("cosim.console")
DIAGRAMS = Path("diagrams")         # the default diagrams: the repository's, from the current folder
PAGE = Path(__file__).resolve().parent / "page"
GAINS = ("P", "I", "D")
# the largest gains the page may set: 40 times the tuned loops' (P 42.5, I 19, D 0.9 on joint 2
# of diagrams/joint_step_tuned.toml, at most) would saturate the 5 N.m torque at any error
GAIN_LIMITS = {"P": 100.0, "I": 100.0, "D": 10.0}     # N.m/rad, N.m/(rad.s), N.m.s/rad


class RobotConsole:
    """The control system of `diagram` (path) live, with the operator's modes.

    hil: (host, port) of the axes, or None for the simulation; record: CSV path."""

    def __init__(self, diagram=None, hil=None, record=None, rate=50.0):
        self.hil, self.record, self.rate = hil, record, rate
        self.path = Path(diagram) if diagram else DIAGRAMS / ("console_hil.toml" if hil
                                                             else "console.toml")
        self.axes = None            # the status/e-stop connection to the axes
        self.axes_status = {}
        self._axes_lock = threading.Lock()
        self._monitor = None
        self._closing = threading.Event()
        self.session = self.operator = None
        self._picture = None            # the diagram's SVG, drawn before the first loop starts
        self._offset, self._samples = 0.0, 0
        self.session_lock = threading.Lock()
        if hil:
            self._connect_axes()
        self._start_session()

    # -- sessions ---------------------------------------------------------------------
    def _start_session(self):
        sets = {}
        if self.hil:
            q0 = self._measured_joint_angles()
            sets = {"operator.q0": q0.tolist(), "refgen.qa_ref0": q0.tolist(),
                    "hil.host": self.hil[0], "hil.port": self.hil[1]}
        diagram = cosim.load(str(self.path), sets)
        block = next((b for b in diagram.blocks.values() if isinstance(b, OperatorReference)),
                     None)
        if block is None:
            raise CosimError(f"{self.path}: a console diagram needs an OperatorReference block")
        signals = [str(r) for r in diagram.logged]
        if block.measured not in signals:
            raise CosimError(f"{self.path}: the measured angles '{block.measured}' must be logged")
        operator = Operator(block)
        session = LiveSession(diagram, signals, rate=self.rate, record=self.record,
                              on_sample=operator.tick, time_offset=self._offset,
                              first_sample=self._samples)
        operator.session = session
        self.session, self.operator, self.block = session, operator, block
        if self._picture is None:       # drawing (ELK in Node.js) takes a second: not in the loop
            try:
                self._picture = diagram_svg(diagram)
            except CosimError as exc:
                self._picture = exc
        session.start()

    def _measured_joint_angles(self):
        """Joint angles (rad) from the axes' measured motor angles, through the gear."""
        with self._axes_lock:
            m = self.axes.read()
        diagram = cosim.load(str(self.path))
        return np.asarray(diagram.blocks["gear"].k, dtype=float) * m.qm

    def restart(self):
        """After an emergency stop on the axes: a new control loop from where they are."""
        with self.session_lock:
            old = self.session
            old.stop()
            self._offset += (old.latest[0] if old.latest else 0.0) + 1.0 / self.rate
            self._samples = old.seq
            self._start_session()

    # -- the axes' side channel --------------------------------------------------------
    def _connect_axes(self):
        from cosim_blocks.robot.axes.client import AxesClient
        host, port = self.hil
        self.axes = AxesClient(host, port, timeout=0.5)
        self.estop_line = AxesClient(host, port, timeout=0.5)   # the e-stop's own connection
        try:
            self.axes.connect()
            self.estop_line.connect()
        except (OSError, ValueError) as exc:
            raise CosimError(f"console: cannot reach the axes at {host}:{port}: {exc}") from None
        self._monitor = threading.Thread(target=self._poll_axes, daemon=True,
                                         name="cosim-console-axes")
        self._monitor.start()

    def _poll_axes(self):
        while not self._closing.is_set():
            try:
                with self._axes_lock:
                    m = self.axes.read()
                self.axes_status = {"enabled": m.enabled, "fault": m.fault,
                                    "watchdog": m.watchdog_tripped,
                                    "in_position": m.in_position,
                                    "moving": bool(np.any(np.abs(m.qmd) > 1e-3))}
            except (OSError, ValueError) as exc:
                self.axes_status = {"fault": True, "error": str(exc)}
            self._closing.wait(0.05)

    def _stop_axes(self):
        """Stop the axes and put their brakes on, in one command (the map's reset: stop, then
        brakes): later set-points are refused by the axes themselves. On a connection of its
        own, so that it never waits for the status poll."""
        self.estop_line.reset()

    # -- commands from the page ----------------------------------------------------------
    def command(self, cmd):
        """One command of the page; returns a reply dict, raises CosimError when refused."""
        kind = cmd.get("cmd")
        if kind == "gains":
            return self._gains(cmd)
        if kind == "estop" and self.hil:
            started = time.monotonic()
            self._stop_axes()
            reply = self.operator.command(cmd)
            self.session._stop.set()     # the loop ends at its next hit (the axes are stopped)
            reply["sent_in_ms"] = round(1e3 * (time.monotonic() - started), 3)
            return reply
        if kind == "reset" and self.hil and self.operator.latched:
            self.operator.command(cmd)
            try:
                self.restart()
            except CosimError as exc:
                raise Refused(f"cannot restart on the axes: {exc}") from None
            return {"message": "emergency stop reset: axes enabled, holding position"}
        return self.operator.command(cmd)

    def _gains(self, cmd):
        if self.hil:
            raise Refused("the axes run their own position loop (seed 5.4); its gains are not "
                          "on the register map")
        unknown = sorted(set(cmd) - {"cmd", *GAINS, "feed_forward"})
        if unknown:
            raise Refused(f"gains: unknown key '{unknown[0]}' (P, I, D, feed_forward)")
        fixed = [key for key in GAINS if key in cmd]
        if fixed and self.gains().get("scheduled"):
            raise Refused(f"gains: the controller's P, I, D come from its gain schedule "
                          f"(gain_table over schedule_q2, schedule_q3, set in the diagram), "
                          f"so {fixed[0]} would change nothing; feed_forward can be set")
        values = {}
        for key in GAINS:
            if key in cmd:
                gains, top = cmd[key], GAIN_LIMITS[key]
                if (not isinstance(gains, list) or len(gains) != 3
                        or not all(isinstance(g, (int, float)) and not isinstance(g, bool)
                                   and 0 <= g <= top for g in gains)):     # no NaN, no inf
                    raise Refused(f"gain {key} must be three numbers >= 0 and <= {top:g}, got "
                                  f"{str(gains)[:60]}")
                values[key] = [float(g) for g in gains]
        if "feed_forward" in cmd:
            if not isinstance(cmd["feed_forward"], bool):
                raise Refused(f"feed_forward must be true or false, got {cmd['feed_forward']!r}")
            values["feed_forward"] = cmd["feed_forward"]
        try:
            self.session.set_parameters("controller", values)
        except ParameterError as exc:
            raise Refused(str(exc)) from None
        return {"message": "gains applied at the next sample", **self.gains()}

    def gains(self):
        c = self.session.diagram.blocks.get("controller")
        if c is None:
            return {}
        return {**{k: np.asarray(getattr(c, k), dtype=float).tolist() for k in GAINS},
                "feed_forward": bool(c.feed_forward),
                "scheduled": np.size(getattr(c, "schedule_q2", [])) > 0}

    def picture(self):
        """The SVG of the console's diagram (CosimError if it could not be drawn)."""
        if isinstance(self._picture, CosimError):
            raise self._picture
        return self._picture

    def layout(self):
        """Which signals the page plots as what (names of the console diagram's outputs)."""
        b, logged = self.block, self.session.signals
        speed = next((r for r in logged if r.endswith(".qad")), None)
        scale = 1.0
        if speed is None and self.hil:          # the axes publish motor speeds: through the gear
            speed = next((r for r in logged if r.endswith(".qmd")), None)
            scale = float(np.mean(self.session.diagram.blocks["gear"].k))
        tool = next((r for r in logged if r.startswith("fk.")), None)
        return {"q_ref": f"{b.name}.q_ref", "p_ref": f"{b.name}.p_ref", "q": b.measured,
                "qd": speed, "qd_scale": scale, "tau": b.torque or None, "p": tool,
                "L1": float(LINK_LENGTHS[0]), "reach": float(LINK_LENGTHS[1] + LINK_LENGTHS[2])}

    def release(self):
        """The operator's page went away: stop jogging."""
        try:
            self.operator.command({"cmd": "jog_stop"})
        except CosimError:
            pass

    def status(self):
        s = self.operator.status()
        s["backend"] = f"axes at {self.hil[0]}:{self.hil[1]}" if self.hil else "simulation"
        s["gains"] = self.gains()
        if self.hil and self.operator.latched:
            s["error"] = None       # the loop ended because the axes were stopped
        elif self.session.error is not None:   # the loop died: nothing moves any more
            s.update(mode="fault", moving=False, info={
                "message": f"the live run stopped: {self.session.error} (the robot holds where "
                           f"it is; restart the console)"})
        s["axes"] = self.axes_status if self.hil else {
            "enabled": self.session.running and not self.operator.latched,
            "fault": self.session.error is not None, "watchdog": None,
            "in_position": s["in_position"]}
        return s

    def close(self):
        """Stop the loop (the blocks finalize: the axes are stopped), keep the recording."""
        self._closing.set()
        if self.session is not None:
            self.session.stop()
        if self.axes is not None:
            self.axes.close()
            self.estop_line.close()


def serve(console, host="127.0.0.1", port=8080, token=None, sock=None):
    """Serve the console's page until Ctrl-C (uvicorn); sock: a socket from cosim.live.address.bind()."""
    import uvicorn

    server = LiveServer(_SessionView(console), str(PAGE), console.command, console.status,
                        on_release=console.release, token=token, title="robot console",
                        layout=console.layout(), urgent=("estop",), host=host,
                        picture=console.picture)
    config = uvicorn.Config(server.app, host=host, port=port, log_level="warning",
                            ws_ping_interval=5.0, ws_ping_timeout=5.0)
    uvicorn.Server(config).run(sockets=[sock] if sock is not None else None)


class _SessionView:
    """The console's current session (a reset on the axes starts a new one)."""

    def __init__(self, console):
        self._console = console

    def __getattr__(self, name):
        return getattr(self._console.session, name)


def default_record_path():
    """console-YYYYmmdd-HHMMSS.csv in the current folder."""
    return os.path.abspath(time.strftime("console-%Y%m%d-%H%M%S.csv"))
