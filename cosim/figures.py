"""Figures of a run: by default one panel per logged port; a diagram's [figures] table may
name a kind with its own drawing (the robot's joint-step and line-move figures)."""
import importlib

from .errors import CosimError

KINDS = {"joint_step": "blocks.robot.figures:joint_step",
         "line_move": "blocks.robot.figures:line_move"}


def draw(diagram, result, path):
    """Draw the diagram's figure of `result` to `path`; returns path."""
    spec = dict(getattr(diagram, "figures", {}) or {})
    kind = spec.pop("kind", "signals")
    if kind == "signals":
        return result.plot(path, spec.get("signals"), title=diagram.name)
    if kind not in KINDS:
        raise CosimError(f"[figures]: unknown kind {kind!r} (one of signals, {', '.join(KINDS)})")
    module, _, name = KINDS[kind].partition(":")
    getattr(importlib.import_module(module), name)(result, path, title=diagram.name, **spec)
    return path
