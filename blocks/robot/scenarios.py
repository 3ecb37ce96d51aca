"""Random scenarios over the robot's workspace: joint steps and line moves with mass errors.

``draw(spec, joint_steps, line_moves, seed)`` reads a sampling specification
(diagrams/scenarios/sampling.toml: distributions in `cosim sweep`'s notation) and
returns a sweep specification {factor: [case, ...]} for ``cosim sweep --cases`` and
``cosim tune --scenarios``: [factors.joint_step] for joint_step* diagrams,
[factors.joint_move] (the same starts and targets for the TrajectoryPlanner's joint
mode) for joint_move*, [factors.line_move] for trajectory_ab*. Every draw goes through
cosim.sweeps.space.sample, so a set is drawn again from its seed. Angles in the
cases are rad, positions m, speeds m/s.
"""
import tomllib

import numpy as np

from cosim.errors import CosimError
from cosim.infiles import read_text
from cosim.sweeps.space import sample

from .kinematics import JOINT_LIMITS, UnreachableError, forward_kinematics
from .trajectory import line_move

_TRIES = 50        # line-move draws per kept move, at most
SPEC_BYTES = 2**20  # a sampling specification file, at most


def read_spec(path):
    """The sampling specification (a dict) of a TOML file: a regular UTF-8 file of at most
    SPEC_BYTES (a FIFO was read for ever)."""
    text = read_text(path, SPEC_BYTES, "sampling specification")
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise CosimError(f"{path}: cannot read the sampling specification ({exc})") from None


def _vectors(distributions, n, seed, name):
    """n draws (n, len) of a list of per-element distributions, one column each."""
    runs = sample({f"{name}[{j + 1}]": d for j, d in enumerate(distributions)}, n, seed)
    return np.array([[run[f"{name}[{j + 1}]"] for j in range(len(distributions))] for run in runs])


def _masses(spec, n, seed):
    """Per case the table entries of the plant's and the model's mass factors."""
    links = spec["links"]
    plant = _vectors([spec["plant"]] * len(links), n, seed, "plant")
    model = _vectors([spec["model"]] * len(links), n, seed + 1, "model")
    out = []
    for a, b in zip(plant, model):
        scales = {link: round(float(v), 4) for link, v in zip(links, b)}
        out.append({"robot.scales": {link: round(float(v), 4) for link, v in zip(links, a)},
                    "controller.scales": scales, "refgen.scales": dict(scales)})
    return out


def _rad(q):
    return [round(float(v), 6) for v in q]


def joint_steps(spec, n, seed):
    """n joint-step cases: start and target within the joint limits, a fraction small steps."""
    lo, hi = np.rad2deg(JOINT_LIMITS[:, 0]), np.rad2deg(JOINT_LIMITS[:, 1])
    start = _vectors(spec["start"], n, seed, "start")
    target = _vectors(spec["target"], n, seed + 1, "target")
    small = np.array([r["small"] for r in sample({"small": "uniform(0, 1)"}, n, seed + 2)]) < spec["small"]
    sign = _vectors([spec["small_sign"]] * 3, n, seed + 3, "sign")
    size = _vectors([spec["small_size"]] * 3, n, seed + 4, "size")
    near = start + sign * size
    near = np.where((near < lo) | (near > hi), start - sign * size, near)    # turn back at a limit
    target = np.where(small[:, None], near, target)
    moves = np.abs(target - start)
    target = np.where(moves < spec["min_move"], start + np.where(start < hi - spec["min_move"], 1, -1)
                      * spec["min_move"], target)
    cases = []
    for q0, q1 in zip(np.deg2rad(start), np.deg2rad(target)):
        cases.append({"planner.initial": _rad(q0), "robot.qa0": _rad(q0), "refgen.qa_ref0": _rad(q0),
                      "controller.qa_ref0": _rad(q0), "planner.final": _rad(q1)})
    return cases


def _monotone(q, min_move, max_reversal):
    """Every joint's path moves at least min_move (rad) net and passes its end by at most
    max_reversal of the net move, nor goes back before its start by more."""
    net = q[-1] - q[0]
    if np.any(np.abs(net) < min_move):
        return False
    progress = (q - q[0]) / net
    return bool(np.all(progress.max(axis=0) <= 1 + max_reversal) and np.all(progress.min(axis=0) >= -max_reversal))


def _follows(q0, target, speed, samples, spec):
    """The line move's plan on ``samples`` intervals exists and moves every joint one way."""
    try:
        plan = line_move(q0, target, speed, n=samples)
    except UnreachableError:
        return False
    return _monotone(plan.q, np.deg2rad(spec["min_move"]), spec["max_reversal"])


def line_moves(spec, n, seed):
    """n line-move cases between reachable points whose joint paths move one way (see sampling.toml)."""
    count = n * _TRIES
    start = np.deg2rad(_vectors(spec["start"], count, seed, "start"))
    end = np.deg2rad(_vectors(spec["end"], count, seed + 1, "end"))
    cases = []
    for q0, q1 in zip(start, end):
        target = forward_kinematics(q1)
        length = float(np.linalg.norm(target - forward_kinematics(q0)))
        if length < spec["min_length"]:
            continue
        if not all(_follows(q0, target, length / spec["duration"], samples, spec) for samples in (20, 200)):
            continue        # a coarse plan first: most draws fail there, at a tenth of the cost
        cases.append({"planner.q0": _rad(q0), "robot.qa0": _rad(q0), "refgen.qa_ref0": _rad(q0),
                      "controller.qa_ref0": _rad(q0), "planner.B": _rad(target), "planner.speed": round(length / spec["duration"], 6)})
        if len(cases) == n:
            return cases
    raise CosimError(f"scenarios: only {len(cases)} of {n} line moves found in {count} draws; "
                     "loosen [line_move] min_move or max_reversal")


def draw(spec, joint_step_count, line_move_count, seed):
    """A sweep specification {'description', 'factors'} of random joint steps and line moves,
    each with its own mass errors, from ``seed`` (draws of different seeds are independent)."""
    seed = int(seed) * 1000
    factors = {}
    if joint_step_count:
        masses = _masses(spec["mass"], joint_step_count, seed + 10)
        factors["joint_step"] = {"diagrams": spec["joint_step"]["diagrams"], "cases": [
            dict(case, **m) for case, m in zip(joint_steps(spec["joint_step"], joint_step_count, seed), masses)]}
    if joint_step_count and "joint_move" in spec:     # the same starts, targets and masses as joint moves
        factors["joint_move"] = {"diagrams": spec["joint_move"]["diagrams"], "cases": [
            {"planner.q0": c["planner.initial"], "planner.q_target": c["planner.final"],
             **{k: v for k, v in c.items() if not k.startswith("planner.")}}
            for c in factors["joint_step"]["cases"]]}
    if line_move_count:
        masses = _masses(spec["mass"], line_move_count, seed + 20)
        factors["line_move"] = {"diagrams": spec["line_move"]["diagrams"], "cases": [
            dict(case, **m) for case, m in zip(line_moves(spec["line_move"], line_move_count, seed + 30), masses)]}
    return {"description": f"{spec.get('description', 'scenarios')}: {joint_step_count} joint steps and "
                           f"{line_move_count} line moves drawn with seed {seed // 1000}",
            "factors": factors}


def write(path, scenarios, source):
    """Write a drawn sweep specification as TOML, one case a line, with a header naming ``source``."""
    import tomli_w

    lines = [f"# Drawn by `cosim scenarios` from {source}; do not edit, draw again.",
             f"description = {tomli_w.dumps({'d': scenarios['description']})[4:].strip()}", ""]
    for name, factor in scenarios["factors"].items():
        lines += [f"[factors.{name}]", f"diagrams = {factor['diagrams']!r}".replace("'", '"'), "cases = ["]
        lines += [f"    {_inline(case)}," for case in factor["cases"]]
        lines += ["]", ""]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines))


def _inline(value):
    if isinstance(value, dict):
        return "{ " + ", ".join(f'"{k}" = {_inline(v)}' for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    return repr(float(value))


def register(subparsers):
    """Add `cosim scenarios` to an argparse subparsers object."""
    parser = subparsers.add_parser(
        "scenarios", help="draw random joint steps and line moves over the robot's workspace",
        description="Draw joint steps and line moves over the joint ranges with mass errors in plant "
                    "and model, as SPEC (a sampling specification, e.g. diagrams/scenarios/sampling.toml) "
                    "says, into a sweep specification for cosim sweep --cases and cosim tune --scenarios.")
    parser.add_argument("spec", help="sampling specification (TOML)")
    parser.add_argument("--joint-steps", type=int, default=500, help="number of joint steps (default 500)")
    parser.add_argument("--line-moves", type=int, default=200, help="number of line moves (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--out", required=True, metavar="SCENARIOS.toml", help="file to write")
    parser.set_defaults(handler=_handle)


def _handle(args):
    if args.joint_steps < 0 or args.line_moves < 0:
        raise CosimError("scenarios: --joint-steps and --line-moves must be >= 0")
    try:
        scenarios = draw(read_spec(args.spec), args.joint_steps, args.line_moves, args.seed)
    except KeyError as exc:
        raise CosimError(f"{args.spec}: the sampling specification lacks {exc.args[0]!r} "
                         "(see diagrams/scenarios/sampling.toml)") from None
    except CosimError as exc:
        raise CosimError(f"{args.spec}: {exc}") from None
    write(args.out, scenarios, args.spec)
    print(f"{args.joint_steps} joint steps and {args.line_moves} line moves (seed {args.seed}) written to {args.out}")
    return 0
