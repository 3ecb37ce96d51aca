"""PID tuning of the joint controller to the seed's requirements (section 1.2).

The requirements: overshoot at most 10 % of the step and stationary error
at most 10 % of the step, per joint, for joint moves and for line moves.

``search`` minimizes, over the logarithms of the nine gains (P, I, D per
joint), the summed tracking cost of the responses plus a heavy penalty for
every figure above its aim (a fraction of the limit, so that the result has
room to spare). The responses come from an ``evaluate(gains)`` callable:
``linear_evaluator`` uses the linearized closed loop (fast; the start), and
``diagram_evaluator`` simulates the nonlinear closed loop of a diagram file.
``tune_diagram`` tunes one gain set for several diagrams at once (a joint
move and a line move) and checks every candidate's phase and stability
margins on the linearized robot.
"""

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from cosim.errors import CosimError

SEED_GAINS = np.array([[1.0, 0.0, 0.1], [1.0, 0.0, 0.1], [1.0, 0.0, 0.0]])   # 6.5-6.8, rows joints, (P, I, D)


@dataclass(frozen=True)
class Requirements:
    """Limits in percent of the step; ``aim`` is the fraction of each limit the search aims below."""
    overshoot: float = 10.0
    stationary_error: float = 10.0
    aim: float = 0.5
    torque_limit: float | None = None      # N.m; figures with 'torque_peak' above it count as violations
    phase_margin: float = 45.0             # deg, least phase margin of each linearized joint loop
    stability_margin: float = 0.5          # least min |1 + L| (peak sensitivity at most 2, i.e. 6 dB)


def step_figures(t, y, y0, reference):
    """Overshoot and stationary error (percent of the step reference - y0) and the normalized IAE (s) of one joint."""
    step = reference - y0
    progress = (np.asarray(y) - y0) / step
    overshoot = max(0.0, float(np.max(progress)) - 1.0) * 100.0
    stationary = abs(1.0 - float(progress[-1])) * 100.0
    iae = float(np.trapezoid(np.abs(1.0 - progress), t))
    return {"overshoot": overshoot, "stationary_error": stationary, "iae": iae}


def violation(figures, requirements):
    """Sum over rows of how far each figure exceeds its aim, relative to the aim (0 when all are met).

    A 'torque_peak' figure (N.m) counts against ``requirements.torque_limit``
    itself; rows with 'phase_margin' (deg) and 'stability_margin' count when
    below the requirements' least values.
    """
    total = 0.0
    for row in figures:
        for key in ("overshoot", "stationary_error"):
            if key in row:
                aim = requirements.aim * getattr(requirements, key)
                total += max(0.0, row[key] - aim) / aim
        for key in ("phase_margin", "stability_margin"):
            if key in row:
                least = getattr(requirements, key)
                total += max(0.0, least - row[key]) / least
        if requirements.torque_limit is not None and "torque_peak" in row:
            # ten times the weight: beyond its limit the torque saturates and the linear model is void
            total += 10.0 * max(0.0, row["torque_peak"] - requirements.torque_limit) / requirements.torque_limit
    return total


def meets(figures, requirements):
    """True when every step row is within the limits (not the aims) of ``requirements``; margin rows are advisory."""
    return all(row["overshoot"] <= requirements.overshoot and row["stationary_error"] <= requirements.stationary_error
               for row in figures if "overshoot" in row)


@dataclass
class TuneResult:
    """Tuned gains (rows joints, columns P, I, D), their figures per joint, and the search's bookkeeping."""
    gains: np.ndarray
    figures: list
    evaluations: int
    meets: bool


def search(evaluate, start, requirements=Requirements(), max_evaluations=150, penalty=100.0, free=None):
    """Search gains from ``start`` (3x3) so that ``evaluate(gains)`` meets ``requirements``.

    ``evaluate`` returns one dict per joint with 'overshoot', 'stationary_error'
    (percent) and 'iae' (s). ``free`` (3x3 bools, default all) marks the gains
    searched; the others keep their start values. Zero start gains that are
    free start at 1 % of the joint's P. Every evaluation is remembered and the
    best one is returned.
    """
    start = np.array(start, float)
    free = np.ones_like(start, bool) if free is None else np.asarray(free, bool)
    begin = start.copy()
    for j in range(start.shape[0]):
        for k in range(start.shape[1]):
            if free[j, k] and begin[j, k] <= 0:
                begin[j, k] = 0.01 * max(begin[j, 0], 1e-3)
    best = {"cost": np.inf}
    count = [0]

    def gains_of(z):
        gains = start.copy()
        gains[free] = np.exp(z)
        return gains

    def cost(z):
        gains = gains_of(z)
        count[0] += 1
        try:
            figures = evaluate(gains)
        except (ArithmeticError, CosimError):
            return 1e6
        value = sum(row.get("iae", 0.0) for row in figures) + penalty * violation(figures, requirements)
        if not np.isfinite(value):
            return 1e6
        if value < best["cost"]:
            best.update(cost=value, gains=gains, figures=figures)
        return value

    z0 = np.log(begin[free])
    simplex = np.vstack([z0] + [z0 + 0.7 * np.eye(z0.size)[i] for i in range(z0.size)])
    scipy.optimize.minimize(cost, z0, method="Nelder-Mead",
                            options={"maxfev": max_evaluations, "initial_simplex": simplex,
                                     "xatol": 1e-3, "fatol": 1e-4})
    if "gains" not in best:
        raise CosimError("tune: no evaluation of the closed loop succeeded; check the diagram and the start gains")
    return TuneResult(gains=best["gains"], figures=best["figures"], evaluations=count[0],
                      meets=meets(best["figures"], requirements))


def linear_evaluator(plant, references, duration, filter_time=1e-3, samples=1000):
    """evaluate(gains) on the linearized plant with all joint loops closed, for a step in every reference.

    ``plant``: torque to motor angle (control.StateSpace, 3 in, 3 out) around
    an operating point; ``references``: the steps of the motor angles (rad);
    the responses run for ``duration`` s. The derivative is filtered with
    ``filter_time`` (s). Figures per joint: step_figures plus 'torque_peak',
    the largest |torque| (N.m) the controller asks for (no limit applied).
    """
    import control
    import scipy.linalg
    from cosim.identify.linearize import pid_state_space

    t = np.linspace(0.0, duration, samples)
    dt = t[1] - t[0]
    r = np.asarray(references, float)
    Ap, Bp, Cp = plant.A, plant.B, plant.C
    n = Ap.shape[0]

    def evaluate(gains):
        c = control.append(*[pid_state_space(*g, filter_time) for g in gains])
        Ac, Bc, Cc, Dc = c.A, c.B, c.C, c.D
        # e = r - Cp xp, u = Cc xc + Dc e, xp' = Ap xp + Bp u, xc' = Ac xc + Bc e
        A = np.block([[Ap - Bp @ Dc @ Cp, Bp @ Cc], [-Bc @ Cp, Ac]])
        if np.max(np.linalg.eigvals(A).real) >= 0:
            raise ArithmeticError("unstable closed loop")
        drive = np.concatenate([Bp @ Dc @ r, Bc @ r])
        m = A.shape[0]
        step = scipy.linalg.expm(np.block([[A, drive[:, None]], [np.zeros((1, m + 1))]]) * dt)
        Phi, Gamma = step[:m, :m], step[:m, m]
        X = np.empty((samples, m))
        x = np.zeros(m)
        for k in range(samples):
            X[k] = x
            x = Phi @ x + Gamma
        y = X[:, :n] @ Cp.T
        u = X[:, n:] @ Cc.T - X[:, :n] @ (Dc @ Cp).T + Dc @ r
        return [dict(step_figures(t, y[:, j], 0.0, r[j]), torque_peak=float(np.max(np.abs(u[:, j]))))
                for j in range(3)]

    return evaluate


GAIN_NAMES = ("P", "I", "D")     # the JointController's gain parameters (3-vectors, one per joint)


def step_rows(diagram, result):
    """Per-joint figures of every 'step' metric of the diagram: cosim.metrics plus the normalized IAE (s).

    Rows carry 'metric' (its name), 'joint' (1-based), 'overshoot' and
    'stationary_error' (percent of the step, cosim.metrics.step_metrics) and
    'iae': the integral of |reference(t_end) - actual| / |step|.
    """
    from cosim import metrics

    specs = diagram.metrics if isinstance(diagram.metrics, list) else [diagram.metrics]
    specs = [s for s in specs if s and s.get("kind") == "step"]
    if not specs:
        raise CosimError(f"{diagram.source or diagram.name}: tune needs a [metrics] table of kind \"step\" "
                         "(signal and reference) to measure overshoot and stationary error")
    rows = []
    for spec in specs:
        actual = np.atleast_2d(result[spec["signal"]].T).T
        reference = np.atleast_2d(result[spec["reference"]].T).T
        for j, row in enumerate(metrics.step_metrics(result.time, actual, reference)):
            if row["stationary_error_pct"] is None:
                continue                                  # this element does not move
            error = np.abs(reference[-1, j] - actual[:, j]) / abs(row["step"])
            rows.append({"metric": spec.get("name", "joints"), "joint": j + 1,
                         "overshoot": row["overshoot_pct"], "stationary_error": row["stationary_error_pct"],
                         "iae": float(np.trapezoid(error, result.time))})
    return rows


def gain_overrides(block, gains, names=GAIN_NAMES):
    """--set style overrides {'block.P': [P1, P2, P3], ...} for a 3x3 gain array (rows joints)."""
    return {f"{block}.{name}": [float(v) for v in np.asarray(gains)[:, k]] for k, name in enumerate(names)}


def diagram_gains(diagram, block, names=GAIN_NAMES):
    """The 3x3 gains (rows joints, columns P, I, D) of ``block`` in a loaded diagram."""
    from cosim.errors import DiagramError

    if block not in diagram.blocks:
        raise DiagramError(f"{diagram.source}: tune --block {block}: no such block "
                           f"(blocks: {', '.join(diagram.blocks)})")
    values = diagram.blocks[block].param_values
    missing = [n for n in names if n not in values]
    if missing:
        raise DiagramError(f"{diagram.source}: block '{block}' has no gain parameter '{missing[0]}' "
                           f"(tune needs {', '.join(names)})")
    return np.column_stack([np.broadcast_to(np.asarray(values[n], float), (3,)) for n in names])


def diagram_evaluator(path, block, names=GAIN_NAMES, t_end=None):
    """evaluate(gains): simulate the diagram file with the block's gains replaced; its step_rows."""
    from cosim.loader import load

    def evaluate(gains):
        diagram = load(path, gain_overrides(block, gains, names))
        return step_rows(diagram, diagram.simulate(t_end=t_end))

    return evaluate


def write_tuned(source, target, block, gains, names=GAIN_NAMES, note=""):
    """Copy diagram file ``source`` to ``target`` with the block's gains replaced.

    The copy is rewritten from the parsed TOML: the source's comments are not
    kept; a header names the source and carries ``note``. Paths inside the
    diagram (subsystem files) stay as written, relative to the target's folder.
    """
    import os
    import tomllib
    import tomli_w

    with open(source, "rb") as fh:
        data = tomllib.load(fh)
    for k, name in enumerate(names):
        data["blocks"][block][name] = [float(f"{v:.6g}") for v in np.asarray(gains)[:, k]]
    if "name" in data:
        data["name"] += ", tuned gains"
    relative = os.path.relpath(os.path.abspath(source), os.path.dirname(os.path.abspath(target)))
    header = f"# Tuned by `cosim tune` from {relative} (gains of block '{block}').\n"
    header += "".join(f"# {line}\n" for line in note.splitlines())
    with open(target, "w", encoding="utf-8") as fh:
        fh.write(header + "\n" + tomli_w.dumps(data))


def _robot_block(diagram):
    """The diagram's FlexibleRobot block (top level), or None."""
    try:
        from cosim_blocks.robot.plant import FlexibleRobot
    except ImportError:
        return None
    return next((b for b in diagram.blocks.values() if isinstance(b, FlexibleRobot)), None)


def _rows_cost(rows, requirements, penalty=100.0):
    return sum(row.get("iae", 0.0) for row in rows) + penalty * violation(rows, requirements)


def _linear_start(diagram, controller, robot, requirements, evaluations, margin_rows):
    """Gains searched on the robot linearized at its qa0, for the motor-angle steps of the diagram's arm-angle metric.

    ``margin_rows(gains)`` adds the margins (and raises on instability) of
    every operating point being tuned. None when the diagram has no step
    metric on the robot's arm angles qa.
    """
    from cosim_blocks.robot.parameters import PARAM_INDEX
    from cosim.identify.linearize import linearize_robot_block

    specs = diagram.metrics if isinstance(diagram.metrics, list) else [diagram.metrics]
    metric = next((s for s in specs if s and s.get("kind") == "step" and s.get("signal") == f"{robot.name}.qa"),
                  None)
    if metric is None:
        return None
    result = diagram.simulate()
    reference = np.atleast_2d(result[metric["reference"]].T).T
    actual = np.atleast_2d(result[metric["signal"]].T).T
    ratios = robot.p_robot[[PARAM_INDEX[f"n{j}"] for j in (1, 2, 3)]]
    motor_steps = (reference[-1] - actual[0]) / ratios
    motor_steps = np.where(np.abs(motor_steps) > 1e-9, motor_steps, 1e-3)
    limit = float(controller.param_values.get("torque_limit", np.inf))
    bounded = Requirements(requirements.overshoot, requirements.stationary_error, requirements.aim,
                           limit if np.isfinite(limit) else None)
    plant = linearize_robot_block(robot)
    filter_time = 1.0 / float(controller.param_values.get("N", 100.0))
    steps = linear_evaluator(plant, motor_steps, diagram.settings.t_end, filter_time)

    def evaluate(gains):
        return steps(gains) + margin_rows(gains)

    return search(evaluate, diagram_gains(diagram, controller.name), bounded, max_evaluations=evaluations).gains


def tune_diagram(paths, block, requirements=Requirements(), max_evaluations=150, linear_evaluations=100,
                 log=print):
    """Tune the P, I, D gains of JointController ``block``, the same in every diagram file of ``paths``.

    The figures are the step metrics of all the diagrams (e.g. a joint move and
    a line move, as section 1.2 asks), each row's 'metric' prefixed by its
    diagram's file name.
    1. Linear start: for the first diagram with a FlexibleRobot whose arm
       angles a step metric measures, the plant is linearized at its qa0
       (analytic Jacobian) and the gains are searched on that linear closed
       loop for the same motor-angle steps, with the controller's torque
       limit as a bound.
    2. The better of the first diagram's gains and the linear result starts
       the search on the simulated diagrams.
    3. Every evaluation also checks, on each diagram's robot linearized at its
       qa0, that the closed loop is stable and each joint loop has the phase
       margin and stability margin (min |1 + L|) of ``requirements``; short
       margins count as violations. Returns (TuneResult with the step figures,
       {diagram name: margin rows of joint_margins}).
    """
    import os
    from cosim.loader import load
    from cosim.identify.linearize import closed_loop_poles, joint_margins, joint_responses, linearize_robot_block

    paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    diagrams = [load(path) for path in paths]
    evaluators = [diagram_evaluator(path, block) for path in paths]
    labels = [os.path.splitext(os.path.basename(path))[0] for path in paths]

    loops = []                                  # (label, plant, responses, filter time) per diagram with a robot
    for label, diagram in zip(labels, diagrams):
        robot = _robot_block(diagram)
        if robot is not None:
            plant = linearize_robot_block(robot)
            loops.append((label, plant, joint_responses(plant),
                          1.0 / float(diagram.blocks[block].param_values.get("N", 100.0))))

    def margin_rows(gains):
        rows = []
        for label, plant, responses, filter_time in loops:
            if np.max(closed_loop_poles(plant, gains, filter_time).real) >= 0:
                raise ArithmeticError(f"{label}: the linearized closed loop is unstable")
            rows += [dict(row, metric=f"{label} margins") for row in
                     joint_margins(plant, gains, filter_time, responses=responses)]
        return rows

    def evaluate(gains):
        rows = margin_rows(gains)
        for label, single in zip(labels, evaluators):
            rows += [dict(row, metric=f"{label} {row['metric']}") for row in single(gains)]
        return rows

    start = diagram_gains(diagrams[0], block)
    candidates = [start]
    for diagram in diagrams:
        robot = _robot_block(diagram)
        linear = None if robot is None else _linear_start(diagram, diagram.blocks[block], robot, requirements,
                                                           linear_evaluations, margin_rows)
        if linear is not None:
            log("linear start: " + _gains_text(linear))
            candidates.append(linear)
            break
    scored = []
    for gains in candidates:
        try:
            rows = evaluate(gains)
        except (ArithmeticError, CosimError) as exc:
            log(f"start {_gains_text(gains)}: {exc}")
            continue
        log("start " + _gains_text(gains) + "\n" + figures_text(rows))
        scored.append((_rows_cost(rows, requirements), gains))
    if not scored:
        raise CosimError("tune: neither the diagram's gains nor the linear start give a stable closed loop")
    best_start = min(scored, key=lambda item: item[0])[1]
    result = search(evaluate, best_start, requirements, max_evaluations=max_evaluations)
    margins = {label: [row for row in margin_rows(result.gains) if row["metric"] == f"{label} margins"]
               for label, *_ in loops}
    for rows in margins.values():
        for row in rows:
            row["closed_loop_stable"] = True      # margin_rows raised otherwise
    result.figures = [row for row in result.figures if "overshoot" in row]
    return result, margins


def _gains_text(gains):
    return "; ".join(f"joint {j + 1}: P {g[0]:.4g}, I {g[1]:.4g}, D {g[2]:.4g}" for j, g in enumerate(gains))


def figures_text(rows):
    """One line per joint and metric: overshoot and stationary error in percent (margin rows: the margins)."""
    lines = []
    for row in rows:
        if "overshoot" in row:
            lines.append(f"  {row['metric']} joint {row['joint']}: overshoot {row['overshoot']:.2f} %, "
                         f"stationary error {row['stationary_error']:.2f} %")
        else:
            lines.append(f"  {row['metric']} joint {row['joint']}: phase margin {row['phase_margin']:.3g} deg, "
                         f"stability margin {row['stability_margin']:.3g}")
    return "\n".join(lines)
