"""Constant-speed runs of the simulated robot, logged as friction data (seed 4.5.2).

The seed tilted the robot so that each axis moves in a horizontal plane (no gravity),
drove one axis at a time at constant motor speed and logged the motor torque. Here
the FlexibleRobot block does the same under a PI speed loop on every motor (the other
axes held at rest), gravity off; the mean torque over the last part of each run is
the data point. At constant speed the torque balance gives tau = n F(n w) with the
block's link-side friction F, so for friction = "coulomb" (6.1: a sign + b v) the
fit of 4.52 to this data returns (n a, n^2 b) and for "viscous" (6.2) c n^2.
"""
import numpy as np

from cosim_blocks.continuous import PID
from cosim_blocks.math import Sum
from cosim_blocks.robot.plant import FlexibleRobot
from cosim_blocks.sources import Constant
from cosim.diagram import Diagram

from .friction import SEED_SPEEDS


def speed_run_diagram(axis, speed, friction="coulomb", motor_form="consistent", kp=0.05, ki=2.0):
    """A diagram driving motor `axis` (1-based) at `speed` (rad/s), the others at rest."""
    reference = np.zeros(3)
    reference[axis - 1] = speed
    diagram = Diagram(f"friction run, axis {axis} at {speed:g} rad/s")
    diagram.add(Constant("speed", value=reference.tolist(), unit="rad/s"))
    diagram.add(Sum("error", signs="+-", n=3, unit="rad/s"))
    diagram.add(PID("speed_loop", kp=kp, ki=ki, n=3, lower=-5.0, upper=5.0,
                    input_unit="rad/s", output_unit="N.m"))
    diagram.add(FlexibleRobot("robot", friction=friction, motor_form=motor_form,
                              overrides={"g": 0.0}))          # tilted: no gravity
    diagram.connect("speed.y", "error.u1")
    diagram.connect("robot.qmd", "error.u2")
    diagram.connect("error.y", "speed_loop.e")
    diagram.connect("speed_loop.y", "robot.tau")
    diagram.log("robot.qmd", "speed_loop.y")
    diagram.mark_unused("robot.qa", "robot.qad", "robot.qm")
    return diagram


def simulated_runs(speeds=None, friction="coulomb", motor_form="consistent", duration=3.0,
                   average_over=1.0, progress=None):
    """{axis: (motor speed, mean torque)} from one simulated run per axis and speed (rad/s, N.m);
    progress(runs done, runs in all) is called after each run."""
    speeds = SEED_SPEEDS if speeds is None else speeds
    total = sum(np.atleast_1d(v).size for v in speeds.values())
    data = {}
    for axis, axis_speeds in sorted(speeds.items()):
        measured, torque = [], []
        for speed in np.atleast_1d(axis_speeds):
            result = speed_run_diagram(axis, float(speed), friction, motor_form).simulate(
                t_end=duration, output_interval=duration / 500)
            late = result.time >= duration - average_over
            measured.append(result[f"robot.qmd[{axis}]"][late].mean())
            torque.append(result[f"speed_loop.y[{axis}]"][late].mean())
            if progress is not None:
                progress(sum(len(m) for m, _ in data.values()) + len(measured), total)
        data[axis] = (np.array(measured), np.array(torque))
    return data


def progress_bar(stream=None):
    """A progress(done, total) callback drawing a bar on `stream` (stderr) when it is a
    terminal, and nothing into a log or a pipe; call .close() at the end."""
    import sys

    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    bar = tqdm(total=0, desc="friction runs", unit="run", file=stream, disable=not stream.isatty())

    def progress(done, total):          # a run takes seconds: draw every one
        bar.total = total
        bar.update(done - bar.n)
        bar.refresh()

    progress.close = bar.close
    return progress
