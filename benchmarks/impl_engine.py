"""(a) The engine running the project's diagram files, with default and with chosen settings.

The timed call is `Diagram.simulate` as a user calls it (plan compiled from the on-disk
caches, warm). Right-hand-side calls are counted in a separate run through a counting
wrapper on the plan. Compile times are measured in fresh processes (see `compile_probe`).
"""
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
    """Right-hand-side evaluations of one run with these options (not timed)."""
    from cosim.simulate import simulate
    diagram = diagram if diagram is not None else load(exp)
    plan = diagram.compile(fast=options.pop("fast", None))
    calls = [0]
    inner = plan.rhs

    def counting(t, x):
        calls[0] += 1
        return inner(t, x)
    plan.rhs = counting
    options.setdefault("rtol", exp.rtol)
    options.setdefault("atol", exp.atol)
    result = simulate(diagram, t_end=exp.t_end, plan=plan, **options)
    return calls[0], result.info.get("solver")
