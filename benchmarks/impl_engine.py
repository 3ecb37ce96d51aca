"""(a) The engine running the project's diagram files, with default and with chosen settings.

The timed call is `Diagram.simulate` as a user calls it (plan compiled from the on-disk
caches, warm). Right-hand-side calls are counted in a separate run through a counting
wrapper on the plan. Compile times are measured in fresh processes (see `compile_probe`).
"""
import dataclasses
import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = {"joint step": ROOT / "diagrams" / "joint_step_noff.toml",
            "line move": ROOT / "diagrams" / "trajectory_ab.toml"}
ARM_ANGLES = "robot.qa"
SOLVER_CANDIDATES = ("LSODA", "BDF", "Radau", "RK45")


class Missing(Exception):
    """An implementation cannot run here; the message says why."""


def diagram_path(exp):
    path = DIAGRAMS.get(exp.name.split(" x")[0])
    if path is None or not path.exists():
        raise Missing(f"{os.path.relpath(path, ROOT) if path else exp.name}: diagram file not on "
                      f"this branch yet")
    return path


def load(exp):
    """The experiment's diagram, loaded (Missing when the file or its blocks are absent)."""
    from cosim.errors import CosimError
    from cosim.loader import load as load_file
    path = diagram_path(exp)
    try:
        return load_file(path)
    except CosimError as exc:
        raise Missing(f"{os.path.relpath(path, ROOT)}: {exc}") from None


def final_angles(result):
    """Final arm angles qa (rad) of a Result."""
    return np.asarray(result[ARM_ANGLES])[-1].copy()


def runner(exp, diagram=None, **options):
    """A callable: one `simulate` of the diagram at the experiment's duration and tolerances."""
    diagram = diagram if diagram is not None else load(exp)
    options.setdefault("rtol", exp.rtol)
    options.setdefault("atol", exp.atol)

    def run():
        result = diagram.simulate(t_end=exp.t_end, **options)
        return final_angles(result), None
    return run


def count_rhs(exp, diagram=None, **options):
    """(right-hand-side calls, Jacobian calls, solver, steps) of one run with these options (not
    timed), as the solvers report them in the result's info.

    A Jacobian of the fused plan is exact: the blocks' partials chained by its program."""
    diagram = diagram if diagram is not None else load(exp)
    options.setdefault("rtol", exp.rtol)
    options.setdefault("atol", exp.atol)
    result = diagram.simulate(t_end=exp.t_end, **options)
    return (result.info.get("rhs_evaluations", 0), result.info.get("jacobian_evaluations", 0),
            result.info.get("solver"), result.info.get("steps", 0))


def _driver(diagram, block, port):
    """The block whose output drives input `block.port` of the (flat) diagram."""
    for conn in diagram.connections:
        if conn.dst.block == block and conn.dst.port == port:
            return diagram.blocks[conn.src.block]
    raise Missing(f"{diagram.source}: nothing drives '{block}.{port}'")


def experiment_of(diagram, exp):
    """The experiment as the diagram file defines it (gains, references, plant form, duration),
    so that every other implementation simulates what the engine simulates; the tolerances
    stay the experiment's."""
    from cosim_blocks.robot.dynamics import MOTOR_CONSISTENT, MOTOR_SEED
    from cosim_blocks.robot.plant import FRICTIONS
    from cosim_blocks.robot.planner import TrajectoryPlanner
    from cosim_blocks.sources import Step

    from .experiments import SampledReference, StepReference
    try:
        robot, refgen, ctrl = (diagram.blocks[n] for n in ("robot", "refgen", "controller"))
    except KeyError as exc:
        raise Missing(f"{diagram.source}: no block {exc} (the suite reads robot, refgen, controller)") \
            from None
    for other in (refgen, ctrl):
        if not np.array_equal(other.p_robot, robot.p_robot):
            raise Missing(f"{diagram.source}: '{other.name}' has its own model parameters; the "
                          f"other implementations model one robot")
    if not np.allclose(refgen.qa_ref0, robot.qa0):
        raise Missing(f"{diagram.source}: refgen.qa_ref0 differs from robot.qa0; the other "
                      f"implementations start both at rest at the same angles")
    if ctrl.anti_windup != "clamping" and np.any(np.asarray(ctrl.I) != 0):
        raise Missing(f"{diagram.source}: the other implementations use clamping anti-windup")
    source = _driver(diagram, "refgen", "qa_ref")
    if isinstance(source, Step):
        initial, final = np.broadcast_arrays(np.atleast_1d(source.initial), np.atleast_1d(source.final))
        reference = StepReference(initial.astype(float), final.astype(float), source.step_time)
    elif isinstance(source, TrajectoryPlanner):
        reference = SampledReference(source.time, source.q)
    else:
        raise Missing(f"{diagram.source}: refgen.qa_ref comes from a {source.type_name()}; the suite "
                      f"knows Step and TrajectoryPlanner")
    motor = {"seed": MOTOR_SEED, "consistent": MOTOR_CONSISTENT}[robot.motor_form]
    return dataclasses.replace(
        exp, t_end=float(diagram.settings.t_end), qa0=np.asarray(robot.qa0, float), reference=reference,
        kp=np.broadcast_to(ctrl.P, (3,)).astype(float), ki=np.broadcast_to(ctrl.I, (3,)).astype(float),
        kd=np.broadcast_to(ctrl.D, (3,)).astype(float), derivative_filter=float(ctrl.N),
        tau_limit=float(ctrl.torque_limit), feedforward=bool(ctrl.feed_forward),
        alpha=float(refgen.alpha), motor_form=motor, friction_model=FRICTIONS[robot.friction],
        p=robot.p_robot.copy())
