"""The operator's modes (seed 5.1, 5.4, 6.3, 7): manual jog, joint move, trajectory, stop, e-stop.

Commands come from the page (angles in deg, positions in cm, speeds in deg/s or cm/s, as
the seed's front panel showed them). `command()` runs in the web server's thread: it
checks a command against the joint limits (4.25), the axes' speed limit (60 deg/s) and
the workspace, plans the move from the current reference and queues it, or refuses it
with a message, so that nothing moves on a bad command. `tick()` runs in the simulation
thread at every sample: it applies the queued moves to the `OperatorReference` block.
Every move starts at the reference the block outputs at that instant: a change of mode
never jumps the set-point. The emergency stop is latched until reset; while latched,
nothing moves.
"""
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from cosim.errors import CosimError
from cosim_blocks.robot.kinematics import (JOINT_LIMITS, describe_point, forward_kinematics,
                                           inverse_kinematics, limit_violations)
from cosim_blocks.robot.trajectory import NI_JOINT_SPEED, Trajectory, joint_move, line_move
from cosim_blocks.sources import spline_output

JOG_DEADMAN = 0.35          # s: a jog stops when the page's keep-alive stops this long
IN_POSITION = np.deg2rad(0.5)   # rad: every joint this close to its reference is in position
SAMPLES_PER_SECOND = 100    # plan samples per second of move (at most the block's capacity)
SPEED_TOL = 1.02            # a planned line may exceed the joint speed limit by 2 % (sampling)
MIN_JOINT_SPEED = np.deg2rad(0.1)   # rad/s: slower jogs and joint moves are refused ...
MIN_LINE_SPEED = 0.001      # m/s: ... as are slower lines (a move of 1e-300 deg/s lasted 1e300 s
                            # and its samples were not finite: the live run died)


class Refused(CosimError):
    """A command the console refuses; the message is shown in the page."""


@dataclass
class Move:
    """A queued move: its mode, how to plan it from a start reference, what to show."""
    mode: str
    plan: object            # q_start (3, rad) -> Trajectory
    first: Trajectory       # the plan made from the reference when the command came
    info: dict


class Operator:
    """Modes of one robot whose set-point is the `OperatorReference` block `block`."""

    def __init__(self, block, session=None):
        self.block, self.session = block, session
        self._queue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self.mode = "hold"
        self.latched = False
        self.info = {}
        self.move_end = 0.0
        self.t = 0.0
        self.q_ref = np.array(block.q0, dtype=float)
        self.qa = self.q_ref.copy()
        self._params = block._params.copy()
        self._jog = None            # (joint, direction, last keep-alive wall time)
        self._y = np.empty(6)

    # -- the web thread -------------------------------------------------------------------
    def command(self, cmd):
        """Check and queue one command; returns a reply dict, raises Refused."""
        kind = cmd.get("cmd")
        if kind == "estop":
            self.latched = True
            self._queue.put(("estop", None))
            return {"message": "emergency stop: latched until reset"}
        if kind == "reset":
            if not self.latched:
                return {"message": "not latched"}
            self._queue.put(("reset", None))
            self.latched = False
            return {"message": "emergency stop reset: holding position"}
        if self.latched:
            raise Refused("emergency stop is latched: reset it first")
        if kind == "stop":
            self._queue.put(("stop", None))
            return {"message": "stop: holding position"}
        if kind == "jog_stop":
            self._queue.put(("jog_stop", None))
            return {"message": "jog released"}
        handlers = {"jog": self._jog_command, "goto_joint": self._goto_joint,
                    "joint_move": self._joint_move, "line": self._line, "check_line": self._line}
        if kind not in handlers:
            raise Refused(f"unknown command '{kind}'")
        move = handlers[kind](cmd)
        if kind == "check_line":
            return {"message": "reachable", **move.info}
        self._queue.put(("move", move))
        return {"message": move.info.get("summary", kind), **move.info}

    def _start(self):
        """The reference now (the plan is checked again from the reference where it starts)."""
        with self._lock:
            return self.q_ref.copy()

    def _jog_command(self, cmd):
        j = _joint(cmd.get("joint"))
        direction = _number(cmd.get("direction", 0), "direction")
        if direction not in (-1.0, 1.0):
            raise Refused("jog direction must be +1 or -1")
        speed = _speed_deg(cmd.get("speed"))
        if self._jog and self._jog[:2] == (j, direction) and self.mode == "manual":
            self._jog = (j, direction, time.monotonic())     # keep-alive of the held button
            return Move("keepalive", None, None, {"summary": "jogging"})
        q0 = self._start()
        lo, hi = JOINT_LIMITS[j]
        end = hi if direction > 0 else lo
        if (end - q0[j]) * direction <= np.deg2rad(0.01):
            raise Refused(f"joint {j + 1} is at its limit {np.rad2deg(end):.4g} deg")

        def plan(q_start):
            target = q_start.copy()
            target[j] = end
            return _joint_plan(q_start, target, speed, profile="trapezoid")

        self._jog = (j, direction, time.monotonic())
        return Move("manual", plan, plan(q0), {"summary": f"jog joint {j + 1} "
                                                f"{'+' if direction > 0 else '-'} at "
                                                f"{np.rad2deg(speed):.4g} deg/s"})

    def _goto_joint(self, cmd):
        j = _joint(cmd.get("joint"))
        angle = np.deg2rad(_number(cmd.get("angle"), "angle"))
        speed = _speed_deg(cmd.get("speed"))
        q0 = self._start()
        target = q0.copy()
        target[j] = angle
        _check_limits(target, "the typed angle")

        def plan(q_start):
            goal = q_start.copy()
            goal[j] = angle
            return _joint_plan(q_start, goal, speed)

        return Move("manual", plan, plan(q0), {"summary": f"joint {j + 1} to "
                                                f"{np.rad2deg(angle):.4g} deg"})

    def _joint_move(self, cmd):
        target = np.deg2rad(_vector(cmd.get("target"), "target"))
        speed = _speed_deg(cmd.get("speed", np.rad2deg(NI_JOINT_SPEED)))
        _check_limits(target, "the target")

        def plan(q_start):
            return _joint_plan(q_start, target, speed)

        first = plan(self._start())
        return Move("joint", plan, first, {"summary": f"joint move to "
                                           f"{np.round(np.rad2deg(target), 3).tolist()} deg, "
                                           f"{first.time[-1]:.3g} s"})

    def _line(self, cmd):
        target = _vector(cmd.get("target"), "target") / 100.0
        speed = _number(cmd.get("speed"), "speed") / 100.0
        if not speed >= MIN_LINE_SPEED:
            raise Refused(f"the line speed must be at least {100 * MIN_LINE_SPEED:g} cm/s, got "
                          f"{100 * speed:.3g}")
        if target[2] < 0:
            raise Refused(f"the point {describe_point(target)} is below the floor (z < 0)")
        ik = inverse_kinematics(target)
        if not ik.valid.any():
            raise Refused(f"the point {describe_point(target)} cannot be reached, {ik.reason}")

        def plan(q_start):
            length = float(np.linalg.norm(target - forward_kinematics(q_start)))
            n = _samples(length / speed, self.block.capacity)
            try:
                traj = line_move(q_start, target, speed, n=n)
            except CosimError as exc:
                raise Refused(str(exc)) from None
            if len(traj.time) > 1:
                rates = np.abs(np.diff(traj.q, axis=0)) / np.diff(traj.time)[:, None]
                worst = rates.max(axis=0)
                j = int(np.argmax(worst / NI_JOINT_SPEED))
                if worst[j] > NI_JOINT_SPEED * SPEED_TOL:
                    slower = 100 * speed * NI_JOINT_SPEED / worst[j]
                    raise Refused(f"this line needs {np.rad2deg(worst[j]):.4g} deg/s on joint "
                                  f"{j + 1}, above the axes' limit of "
                                  f"{np.rad2deg(NI_JOINT_SPEED):.4g} deg/s: at most "
                                  f"{slower:.3g} cm/s")
            return traj

        q0 = self._start()
        first = plan(q0)
        branch = _branch(target, first.q[-1])
        start = forward_kinematics(q0)
        info = {"branch": branch, "duration": float(first.time[-1]),
                "start_cm": np.round(100 * start, 3).tolist(),
                "target_cm": np.round(100 * target, 3).tolist(),
                "end_deg": np.round(np.rad2deg(first.q[-1]), 3).tolist(),
                "summary": f"line to {np.round(100 * target, 2).tolist()} cm at "
                           f"{100 * speed:.3g} cm/s, {first.time[-1]:.3g} s, IK branch {branch}"}
        return Move("trajectory", plan, first, info)

    # -- the simulation thread --------------------------------------------------------------
    def tick(self, t, values):
        """Apply queued commands at time t (s); values: the tapped signals."""
        measured = values.get(self.block.measured)
        self._eval(t)
        with self._lock:
            self.t = t
            if measured is not None:
                self.qa = np.array(measured, dtype=float)
        while True:
            try:
                kind, move = self._queue.get_nowait()
            except queue.Empty:
                break
            if kind == "estop":
                self._hold(t, self.qa if measured is not None else self.q_ref, "estop")
            elif kind in ("stop", "reset") or (kind == "jog_stop" and self.mode == "manual"):
                self._jog = None
                self._hold(t, self.q_ref, "hold")
            elif kind == "move" and move.mode != "keepalive" and not self.latched:
                self._apply(t, move)
        if self._jog and time.monotonic() - self._jog[2] > JOG_DEADMAN and self.mode == "manual":
            self._jog = None
            self._hold(t, self.q_ref, "hold")       # the button's keep-alive stopped
        if self.mode in ("joint", "trajectory", "manual") and t >= self.move_end and not self._jog:
            self.mode = "hold"

    def _apply(self, t, move):
        q_start = self.q_ref.copy()
        traj = move.first
        if np.max(np.abs(traj.q[0] - q_start)) > 1e-9:    # the reference moved since: re-plan
            try:
                traj = move.plan(q_start)
            except Refused as exc:
                self.info = {"message": f"refused: {exc}"}
                return
        times = traj.time + t
        if len(times) < 2:
            self._hold(t, q_start, "hold")
            return
        self._write(self.block.plan_params(times, traj.q, traj.p))
        self.mode, self.move_end, self.info = move.mode, float(times[-1]), move.info

    def _hold(self, t, q, mode):
        q = np.array(q, dtype=float)
        self._write(self.block.plan_params([t, t + 1.0], np.vstack([q, q])))
        self.mode, self.move_end = mode, t
        self._eval(t)

    def _write(self, params):
        self._params = params
        if self.session is not None:
            self.session.write_kernel_params(self.block.name, params)

    def _eval(self, t):
        spline_output(t, self._y[:0], self._y[:0], self._y[:0], self._params, self._y)
        with self._lock:
            self.q_ref = self._y[:3].copy()

    # -- what the page shows ----------------------------------------------------------------
    def status(self):
        with self._lock:
            error = self.q_ref - self.qa
            return {"mode": "estop" if self.latched else self.mode, "latched": self.latched,
                    "t": self.t, "moving": self.t < self.move_end or self._jog is not None,
                    "in_position": bool(np.all(np.abs(error) < IN_POSITION)
                                        and self.t >= self.move_end),
                    "q_ref_deg": np.rad2deg(self.q_ref).round(4).tolist(),
                    "qa_deg": np.rad2deg(self.qa).round(4).tolist(),
                    "tool_cm": np.round(100 * forward_kinematics(self.qa), 3).tolist(),
                    "info": self.info}


def _joint_plan(q_start, target, speed, profile="quintic"):
    duration = 1.9 * np.max(np.abs(target - q_start)) / speed + 0.5
    return joint_move(q_start, target, speed, profile=profile,
                      n=_samples(duration, 2001))


def _samples(duration, capacity):
    return int(min(capacity - 1, max(20, np.ceil(duration * SAMPLES_PER_SECOND))))


def _branch(point, q):
    """The number (1..4, Appendix B) of the inverse-kinematics branch q lies on."""
    ik = inverse_kinematics(point, theta1=q[0])
    distance = np.nanmax(np.abs(ik.branches - q), axis=1)
    return int(np.nanargmin(distance)) + 1


def _check_limits(q, what):
    bad = limit_violations(q)
    if bad:
        raise Refused(f"{what} is outside the joint limits (4.25): {', '.join(bad)}")


def _number(value, name):
    """A JSON number as a finite float (not a string, a boolean or an integer beyond floats)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Refused(f"{name} must be a number, got {repr(value)[:40]}")
    try:
        x = float(value)
    except OverflowError:
        x = np.inf
    if not np.isfinite(x):
        raise Refused(f"{name} must be finite, got {str(value)[:40]}")
    return x


def _vector(value, name):
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise Refused(f"{name} must have three values, got {value!r}")
    return np.array([_number(v, name) for v in value])


def _joint(value):
    j = _number(value, "joint")
    if j not in (1, 2, 3):
        raise Refused(f"joint must be 1, 2 or 3, got {value!r}")
    return int(j) - 1


def _speed_deg(value):
    """A joint speed typed in deg/s, as rad/s, within the axes' 60 deg/s."""
    speed = np.deg2rad(_number(value, "speed"))
    if not speed >= MIN_JOINT_SPEED * (1 - 1e-9):
        raise Refused(f"the speed must be at least {np.rad2deg(MIN_JOINT_SPEED):g} deg/s, got "
                      f"{np.rad2deg(speed):.3g}")
    if speed > NI_JOINT_SPEED * (1 + 1e-9):
        raise Refused(f"the speed {np.rad2deg(speed):.4g} deg/s exceeds the axes' limit of "
                      f"{np.rad2deg(NI_JOINT_SPEED):.4g} deg/s")
    return speed
