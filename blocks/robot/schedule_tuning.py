"""A JointController gain table tuned point by point: the search of `cosim tune --scenarios` on each
grid point's share of the training scenarios.

The schedule (schedule.py) reads qa_ref, which for a joint step is its target from
t = 0 on; so each joint-step case belongs to the grid point nearest its target
(joint angles 2 and 3, rad, in units of the grid's spacing). ``tune_table`` tunes
P, I, D per point on its cases with cosim.identify.tune.tune_diagram (the same
cost, limits and bounded Nelder-Mead search) and returns the table; a point
without cases keeps the start gains. ``write_scheduled`` writes the diagram with
the table.
"""
import os
import tempfile

import numpy as np

from cosim.identify import tune

from . import scenarios


def partition(cases, q2, q3, target="planner.final"):
    """Per grid point (i, k) of q2 x q3 (rad) the cases whose target (case[target][1:3]) is nearest,
    distances measured in grid spacings (an axis of one point counts as no distance)."""
    q2, q3 = np.asarray(q2, float), np.asarray(q3, float)
    scale = [np.ptp(q) / (q.size - 1) if q.size > 1 else np.inf for q in (q2, q3)]
    groups = {(i, k): [] for i in range(q2.size) for k in range(q3.size)}
    for case in cases:
        a, b = case[target][1], case[target][2]
        nearest = min(groups, key=lambda ik: ((a - q2[ik[0]]) / scale[0]) ** 2 + ((b - q3[ik[1]]) / scale[1]) ** 2)
        groups[nearest].append(case)
    return groups


def tune_table(path, start, cases, q2, q3, factor="joint_step", evaluations=10, step=0.3, aim=0.8,
               scheduler="sync", workers=None, log=print):
    """The gain table (len(q2) x len(q3) x [P, I, D] x 3 joints) of diagram ``path`` tuned per grid
    point from ``start`` (3 joints x [P, I, D]) on the ``factor`` cases nearest each point."""
    from cosim.sweeps.run import Pool

    start = np.asarray(start, float)
    table = np.empty((len(q2), len(q3), 3, 3))
    params = tune.gain_paths("controller")
    pattern = [os.path.basename(path)]
    with Pool(scheduler, workers) as pool, tempfile.TemporaryDirectory(prefix="cosim_schedule_") as folder:
        for (i, k), group in partition(cases, q2, q3).items():
            where = f"q2 = {np.degrees(q2[i]):.0f} deg, q3 = {np.degrees(q3[k]):.0f} deg"
            if not group:
                table[i, k] = start.T
                log(f"{where}: no case, the start gains")
                continue
            file = os.path.join(folder, f"point_{i}_{k}.toml")
            scenarios.write(file, {"description": where, "factors": {factor: {"diagrams": pattern,
                                                                               "cases": group}}}, "tune_table")
            result = tune.tune_diagram([path], params, tune.Requirements(aim=aim), evaluations, scenarios=file,
                                       scheduler=pool, step=step, start=start, log=lambda line: None)
            table[i, k] = result.gains.T
            worst = max(max(r["overshoot"], r["stationary_error"]) for r in result.figures)
            log(f"{where}: {len(group)} cases, worst figure {worst:.1f} %, {tune.values_text(params, result.gains)}")
    return table


def write_scheduled(source, target, q2, q3, table, note=""):
    """Write diagram ``source`` as ``target`` with the controller scheduled on the table."""
    table = np.round(np.asarray(table, float), 6)
    tune.write_diagram(source, target, {"controller.schedule_q2": [float(v) for v in q2],
                                        "controller.schedule_q3": [float(v) for v in q3],
                                        "controller.gain_table": table.tolist()}, note,
                       title="Written by cosim_blocks.robot.schedule_tuning from {source}.", suffix=", scheduled gains")
