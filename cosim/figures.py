"""Figures of a run: by default one panel per logged port; a diagram's [figures] table may
name a kind with its own drawing (the robot's joint-step and line-move figures)."""
import importlib

from .errors import CosimError

KINDS = {"joint_step": "cosim_blocks.robot.figures:joint_step",
         "line_move": "cosim_blocks.robot.figures:line_move"}


KEYS = {"signals": {"kind", "signals"},
        "joint_step": {"kind", "signal", "reference", "compare", "compare_label"},
        "line_move": {"kind", "position", "reference", "compare", "compare_label"}}


def validate(spec, diagram):
    """CosimError unless a [figures] table has a known kind, known keys and recorded signals."""
    from .metrics import check_signal
    if not isinstance(spec, dict):
        raise CosimError(f"[figures] must be a table, got {type(spec).__name__}")
    kind = spec.get("kind", "signals")
    if kind not in KEYS:
        raise CosimError(f"[figures]: unknown kind {kind!r} (one of {', '.join(KEYS)})")
    unknown = sorted(set(spec) - KEYS[kind])
    if unknown:
        raise CosimError(f"[figures]: unknown key '{unknown[0]}' for kind \"{kind}\" "
                         f"(known: {', '.join(sorted(KEYS[kind]))})")
    names = spec.get("signals", [])
    if not isinstance(names, list):
        raise CosimError("[figures] signals: must be a list of signal names")
    names = names + [spec[k] for k in ("signal", "position", "reference") if k in spec]
    for name in names:
        check_signal(name, diagram, "[figures]")
    for key in ("compare", "compare_label"):
        if key in spec and not isinstance(spec[key], str):
            raise CosimError(f"[figures] {key}: must be a string, got {spec[key]!r}")


def draw(diagram, result, path):
    """Draw the diagram's figure of `result` to `path`; returns path."""
    spec = dict(getattr(diagram, "figures", {}) or {})
    kind = spec.pop("kind", "signals")
    if kind == "signals":
        result.plot(path, spec.get("signals"), title=diagram.name)
        return path
    if kind not in KINDS:
        raise CosimError(f"[figures]: unknown kind {kind!r} (one of signals, {', '.join(KINDS)})")
    if "compare" in spec:          # another diagram to draw beside this run, e.g. the simulation
        spec["compare"] = _run_compare(diagram, spec.pop("compare"), spec.pop("compare_label", None))
    module, _, name = KINDS[kind].partition(":")
    getattr(importlib.import_module(module), name)(result, path, title=diagram.name, **spec)
    return path


def _run_compare(diagram, path, label):
    import os

    from .loader import load
    base = os.path.dirname(os.path.abspath(diagram.source)) if diagram.source else "."
    other = load(os.path.join(base, path))
    result = other.simulate()
    result.info["label"] = label or other.name
    return result
