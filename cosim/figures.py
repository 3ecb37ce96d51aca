"""Figures of a run: by default one panel per logged port; a diagram's [figures] table may
name a kind with its own drawing, registered by an application in the entry-point group
`cosim.figures` (the robot's joint_step and line_move: pyproject.toml)."""
from importlib.metadata import entry_points

from .errors import CosimError


def kinds():
    """{kind: entry point} of the registered figure kinds."""
    return {point.name: point for point in entry_points(group="cosim.figures")}


def draw(diagram, result, path):
    """Draw the diagram's figure of `result` to `path`; returns path."""
    spec = dict(getattr(diagram, "figures", {}) or {})
    kind = spec.pop("kind", "signals")
    if kind == "signals":
        return result.plot(path, spec.get("signals"), title=diagram.name)
    registered = kinds()
    if kind not in registered:
        raise CosimError(f"[figures]: unknown kind {kind!r} (one of signals, {', '.join(sorted(registered))})")
    if "compare" in spec:          # another diagram to draw beside this run, e.g. the simulation
        spec["compare"] = _run_compare(diagram, spec.pop("compare"), spec.pop("compare_label", None))
    registered[kind].load()(result, path, title=diagram.name, **spec)
    return path


def _run_compare(diagram, path, label):
    import os

    from .loader import load
    base = os.path.dirname(os.path.abspath(diagram.source)) if diagram.source else "."
    other = load(os.path.join(base, path))
    result = other.simulate()
    result.info["label"] = label or other.name
    return result
