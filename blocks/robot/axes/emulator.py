"""Emulator of the NI cRIO-9022 with three NI 9514 axes, served over Modbus/TCP.

A separate server process: the axes' position loops run on the flexible robot
plant in servo ticks (10 kHz by default) paced to the wall clock
(blocks/robot/axes/servo.py); the host-visible measurements are refreshed at
--update-hz with --jitter; a watchdog stops the axes when the host's heartbeat
stalls. The register map is
blocks/robot/axes/registers.py (docs/hil.md). Run: python -m cosim_blocks.robot.axes.emulator --help
"""

import asyncio
import logging
import math
import signal
import sys
import time

import numpy as np

from cosim.errors import CosimError
from cosim_blocks.robot.axes import registers as R

log = logging.getLogger(__name__)

# Joint ranges of the seed's (4.25), deg, arm side.
JOINT_RANGE_DEG = np.array([[-180.0, 180.0], [-30.0, 210.0], [-135.0, 135.0]])

# Position-loop gains per axis, motor side (kp N.m/rad, ki N.m/(rad.s), kd and kv
# N.m.s/rad), tuned for the 10 kHz servo loop on both motor forms: a 100, 40, 80 deg
# motor move at the default speed limit settles within 0.1 deg in 1.5 s with about
# 3 deg overshoot (the profile has no acceleration limit). Lower servo rates need
# lower kv (the motor alone has only Imzz = 6.4e-5 kg.m2).
DEFAULT_GAINS = {"kp": [3.0, 4.0, 3.5], "ki": [5.0, 10.0, 30.0], "kd": [0.0, 0.0, 0.0],
                 "kv": [0.25, 0.35, 0.05], "kvff": [0.25, 0.35, 0.05],
                 "tau_max": [5.0, 5.0, 5.0]}

EXC_ADDRESS = 0x02   # ILLEGAL DATA ADDRESS
EXC_VALUE = 0x03     # ILLEGAL DATA VALUE
EXC_STATE = 0x04     # SERVER DEVICE FAILURE: not allowed in the present state


class Refused(Exception):
    """A write the controller refuses; code is the Modbus exception code."""

    def __init__(self, code, reason):
        super().__init__(reason)
        self.code = code


class Controller:
    """The cRIO: register bank, command state machine, refresh schedule, watchdog.

    axes: a ServoAxes; qm_range: (3, 2) motor-angle limits (rad); watchdog_s:
    the longest heartbeat stall (s); update_hz, jitter: refresh rate of the
    measurements and its relative spread (each interval is 1/update_hz times a
    uniform factor in [1 - jitter, 1 + jitter]); rng: a numpy Generator.
    """

    def __init__(self, axes, qm_range, watchdog_s=0.5, update_hz=100.0, jitter=0.0, rng=None):
        if not update_hz > 0:
            raise CosimError(f"hil-emulator: --update-hz must be > 0, got {update_hz}")
        if not 0 <= jitter < 1:
            raise CosimError(f"hil-emulator: --jitter must be in [0, 1), got {jitter}")
        if not 0 < watchdog_s <= 65.0:
            raise CosimError(f"hil-emulator: --watchdog-s must be in (0, 65], got {watchdog_s}")
        self.axes = axes
        self.qm_range = np.asarray(qm_range, dtype=float)
        self.watchdog_ticks = max(1, round(watchdog_s / axes.dt))
        self.update_hz = float(update_hz)
        self.jitter = float(jitter)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.command = R.CMD_NONE
        self.heartbeat = 0
        self.heartbeat_tick = 0
        self.fault = False
        self.watchdog_tripped = False
        self.update_count = 0
        self.table = [0] * R.N_REGISTERS
        self.next_refresh = 0
        self._refresh()

    # -- time ---------------------------------------------------------------
    def _interval_ticks(self):
        factor = 1.0 + self.jitter * self.rng.uniform(-1.0, 1.0)
        return max(1, round(factor / (self.update_hz * self.axes.dt)))

    def run_until(self, tick):
        """Advance the axes to servo tick `tick`, refreshing and watching on the way."""
        ax = self.axes
        while ax.ticks < tick:
            stop_at = min(tick, self.next_refresh)
            if self._watching():
                stop_at = min(stop_at, self.heartbeat_tick + self.watchdog_ticks)
            ax.advance(max(stop_at, ax.ticks + 1) - ax.ticks)
            if self._watching() and ax.ticks >= self.heartbeat_tick + self.watchdog_ticks:
                self._trip()
            if ax.ticks >= self.next_refresh:
                self._refresh()

    def _watching(self):
        return bool(self.axes.enabled.any()) and not self.watchdog_tripped

    def _trip(self):
        stall = (self.axes.ticks - self.heartbeat_tick) * self.axes.dt
        self.axes.stop()
        self.fault = True
        self.watchdog_tripped = True
        log.warning("watchdog tripped: heartbeat stalled %.3f s (timeout %.3f s); axes stopped",
                    stall, self.watchdog_ticks * self.axes.dt)

    # -- status and registers -------------------------------------------------
    def axis_status(self):
        """Status bits of each axis."""
        ax = self.axes
        out = []
        for j in range(R.N_AXES):
            s = 0
            s |= R.ST_ENABLED if ax.enabled[j] else 0
            s |= R.ST_FAULT if self.fault else 0
            s |= R.ST_IN_POSITION if ax.in_position[j] else 0
            s |= R.ST_WATCHDOG if self.watchdog_tripped else 0
            s |= R.ST_MOVING if ax.moving[j] else 0
            out.append(s)
        return out

    def status(self):
        """Controller status bits."""
        ax = self.axes
        s = 0
        s |= R.ST_ENABLED if ax.enabled.all() else 0
        s |= R.ST_FAULT if self.fault else 0
        s |= R.ST_IN_POSITION if ax.in_position.all() else 0
        s |= R.ST_WATCHDOG if self.watchdog_tripped else 0
        s |= R.ST_MOVING if ax.moving.any() else 0
        return s

    def _put(self, name, value):
        reg = R.BY_NAME[name]
        self.table[reg.address:reg.end] = R.encode(reg, value)

    def _refresh(self):
        """Publish a consistent snapshot: what the host reads until the next refresh."""
        ax = self.axes
        self.update_count = (self.update_count + 1) & 0xFFFF
        qm, qmd, ferr, st, target = (ax.qm, ax.qmd, ax.following_error, self.axis_status(),
                                     ax.target)
        self._put("MAP_VERSION", R.MAP_VERSION)
        self._put("STATUS", self.status())
        self._put("WATCHDOG_MS", round(self.watchdog_ticks * ax.dt * 1000))
        self._put("UPDATE_COUNT", self.update_count)
        self._put("TIME_MS", round(ax.ticks * ax.dt * 1000) & 0xFFFFFFFF)
        self._put("COMMAND", self.command)
        self._put("HEARTBEAT", self.heartbeat)
        for j in range(R.N_AXES):
            self._put(f"QM_REF[{j + 1}]", target[j])
            self._put(f"QM[{j + 1}]", qm[j])
            self._put(f"QMD[{j + 1}]", qmd[j])
            self._put(f"FOLLOWING_ERROR[{j + 1}]", ferr[j])
            self._put(f"AXIS_STATUS[{j + 1}]", st[j])
        self.next_refresh = ax.ticks + self._interval_ticks()

    # -- writes ---------------------------------------------------------------
    def write(self, address, words):
        """Check a write whole against the present state, then apply it; raise Refused."""
        end = address + len(words)
        if address < R.WRITE_START or end > R.WRITE_END:
            raise Refused(EXC_ADDRESS, f"write to {address}..{end - 1} outside the "
                          f"writable registers {R.WRITE_START}..{R.WRITE_END - 1}")
        values = {}
        for reg in R.REGISTERS:
            if reg.end <= address or reg.address >= end:
                continue
            if reg.address < address or reg.end > end:
                raise Refused(EXC_ADDRESS, f"partial write of {reg.name} (a {reg.type} "
                              f"must be written whole)")
            values[reg.name] = R.decode(reg, words[reg.address - address:reg.end - address])
        if "COMMAND" in values:
            self._check_command(values["COMMAND"])
        refs = {j: values[f"QM_REF[{j + 1}]"] for j in range(R.N_AXES)
                if f"QM_REF[{j + 1}]" in values}
        for j, q in refs.items():
            self._check_setpoint(j, q)
        if "COMMAND" in values:
            self._apply_command(values["COMMAND"])
        if "HEARTBEAT" in values and values["HEARTBEAT"] != self.heartbeat:
            self.heartbeat = values["HEARTBEAT"]
            self.heartbeat_tick = self.axes.ticks
        for j, q in refs.items():
            self.axes.set_target(j, q)

    def _check_command(self, code):
        if code not in (R.CMD_ENABLE, R.CMD_STOP, R.CMD_RESET):
            raise Refused(EXC_VALUE, f"bad command {code} (1 enable, 2 stop, 3 reset)")
        if code == R.CMD_ENABLE and self.fault:
            raise Refused(EXC_STATE, "enable refused: controller faulted, reset first")

    def _check_setpoint(self, j, q):
        name = f"QM_REF[{j + 1}]"
        if not math.isfinite(q):
            raise Refused(EXC_VALUE, f"{name} = {q} is not a finite number")
        lo, hi = self.qm_range[j]
        if not lo <= q <= hi:
            raise Refused(EXC_VALUE, f"{name} = {q:.6g} rad outside [{lo:.6g}, {hi:.6g}] rad")
        if self.fault:
            raise Refused(EXC_STATE, f"{name} refused: controller faulted, reset first")
        if not self.axes.enabled[j]:
            raise Refused(EXC_STATE, f"{name} refused: axis {j + 1} not enabled")

    def _apply_command(self, code):
        self.command = code
        if code == R.CMD_ENABLE:
            self.axes.enable()
            self.heartbeat_tick = self.axes.ticks
            log.info("enable: axes hold qm = %s rad", np.round(self.axes.qm, 4).tolist())
        elif code == R.CMD_STOP:
            self.axes.stop()
            log.info("stop: axes hold the profile position")
        else:
            self.axes.stop()
            self.axes.disable()
            self.fault = False
            self.watchdog_tripped = False
            log.info("reset: faults cleared, axes disabled (brakes on)")

    async def on_access(self, function_code, start_address, address, count, registers,
                        set_values):
        """pymodbus SimDevice action: reads get the published table; writes are checked."""
        if set_values is None:
            registers[:R.N_REGISTERS] = self.table
            return None
        try:
            self.write(address, [int(v) for v in set_values])
        except Refused as exc:
            log.warning("refused write (function %d) at %d..%d: %s", function_code, address,
                        address + count - 1, exc)
            from pymodbus.constants import ExcCodes

            return ExcCodes(exc.code)
        return None


def robot_axes(qa0=(0.0, 0.0, 0.0), backlash_deg=0.0, speed_deg_s=60.0, servo_hz=10000.0,
               motor_form="consistent", friction="viscous", gains=None):
    """ServoAxes on the project's flexible robot plant, at rest at arm angles qa0 (rad).

    speed_deg_s: speed limit of the axes' profiles, deg/s of the joints (as the
    seed's 60 deg/s, section 6.3.1); the motors turn 1/n times faster.

    motor_form: "consistent" (physical) or "seed" (Appendix C's literal form);
    friction: "viscous" (6.2), "coulomb" (6.1) or "seed" (Appendix C's Ffric).
    The plant is integrated with RK4 substeps of at most 0.1 ms."""
    from cosim_blocks.robot import dynamics as dyn
    from cosim_blocks.robot.parameters import PARAM_INDEX, load_parameters
    from cosim_blocks.robot.axes.servo import ServoAxes

    forms = {"seed": dyn.MOTOR_SEED, "consistent": dyn.MOTOR_CONSISTENT}
    frictions = {"viscous": dyn.FRICTION_VISCOUS, "coulomb": dyn.FRICTION_COULOMB,
                 "seed": dyn.FRICTION_SEED}
    p = load_parameters().vector
    gear = p[PARAM_INDEX["n1"]:PARAM_INDEX["n1"] + 3]
    x0 = np.zeros(12)
    dyn.equilibrium(np.asarray(qa0, dtype=np.float64), p, x0)
    g = dict(DEFAULT_GAINS, **(gains or {}))
    g["vmax"] = math.radians(speed_deg_s) / gear   # joint speed limit -> motor side
    return ServoAxes(p, (forms[motor_form], frictions[friction]), gear,
                     x0, g, backlash=math.radians(backlash_deg), dt=1.0 / servo_hz,
                     n_sub=max(1, math.ceil(1e4 / servo_hz - 1e-9)))


def motor_range(gear):
    """(3, 2) motor-angle limits (rad) from the joint ranges (4.25) and gear ratios n."""
    return np.radians(JOINT_RANGE_DEG) / np.asarray(gear)[:, None]


def _server_device(controller):
    from pymodbus.simulator import DataType, SimData, SimDevice

    # access is checked (and refusals logged) by Controller.write, not by pymodbus
    simdata = [SimData(r.address, count=r.width, values=0, datatype=DataType.REGISTERS)
               for r in R.REGISTERS]
    return SimDevice(id=0, simdata=simdata, action=controller.on_access)


async def serve(controller, host, port, duration_s=0.0, chunk_s=0.002, max_lag_s=0.25):
    """Serve the register map and run the servo ticks paced to the wall clock.

    Runs until SIGINT/SIGTERM or, when duration_s > 0, for duration_s seconds.
    """
    from pymodbus.server import ModbusTcpServer

    def on_connect(connected):
        log.info("host %s", "connected" if connected else "disconnected")

    server = ModbusTcpServer(_server_device(controller), address=(host, port),
                             trace_connect=on_connect)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await server.serve_forever(background=True)
    except RuntimeError:
        raise CosimError(f"hil-emulator: cannot listen on {host}:{port} (in use, or not an "
                         f"address of this machine)") from None
    log.info("serving Modbus/TCP on %s:%d (servo %.0f Hz, refresh %.1f Hz, jitter %.2f, "
             "watchdog %.3f s)", host, port, 1.0 / controller.axes.dt, controller.update_hz,
             controller.jitter, controller.watchdog_ticks * controller.axes.dt)
    ax = controller.axes
    dt = ax.dt
    t0 = time.monotonic() - ax.ticks * dt
    max_lag = max(1, round(max_lag_s / dt))
    try:
        while not stop.is_set():
            now = time.monotonic()
            if duration_s > 0 and now - t0 >= duration_s:
                break
            due = int((now - t0) / dt)
            if due - ax.ticks > max_lag:
                lost = due - ax.ticks - max_lag
                t0 += lost * dt
                due -= lost
                log.warning("servo loop fell %.3f s behind the wall clock; dropped it",
                            lost * dt)
            controller.run_until(due)
            try:
                await asyncio.wait_for(stop.wait(), chunk_s)
            except asyncio.TimeoutError:
                pass
    finally:
        await server.shutdown()
        log.info("stopped after %.3f s emulated", ax.ticks * dt)


def run(args):
    """Entry point of `cosim hil-emulator` (args from cosim_blocks.robot.axes.cli.add_arguments)."""
    logging.basicConfig(format="%(asctime)s hil-emulator %(levelname)s %(message)s")
    log.setLevel(getattr(logging, args.log_level.upper()))
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        log.warning("binding to %s: reachable from other machines", args.host)
    if args.servo_hz < 5000:
        log.warning("the default gains are tuned for a 10 kHz servo loop; at %g Hz the "
                    "position loops may be unstable", args.servo_hz)
    log.info("preparing the robot plant (numba compile on first run)")
    axes = robot_axes(qa0=args.qa0, backlash_deg=args.backlash_deg,
                      speed_deg_s=args.speed_deg_s, servo_hz=args.servo_hz,
                      motor_form=args.motor_form, friction=args.friction)
    axes.advance(1)  # compile (or load) the numba code before serving
    axes.holding_torque()
    controller = Controller(axes, motor_range(axes.gear), watchdog_s=args.watchdog_s,
                            update_hz=args.update_hz, jitter=args.jitter,
                            rng=np.random.default_rng(args.seed))
    asyncio.run(serve(controller, args.host, args.port, duration_s=args.duration_s))
    return 0


def main(argv=None):
    """`python -m cosim_blocks.robot.axes.emulator [options]`."""
    import argparse

    from cosim_blocks.robot.axes.cli import add_arguments

    parser = argparse.ArgumentParser(prog="hil-emulator", description=__doc__.splitlines()[0])
    add_arguments(parser)
    try:
        return run(parser.parse_args(argv))
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
