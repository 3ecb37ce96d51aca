"""Figures of a run: by default one panel per logged port; a diagram's [figures] table may
name a kind with its own drawing, registered by an application in the entry-point group
`cosim.figures` (the robot's joint_step and line_move: pyproject.toml)."""
from importlib.metadata import entry_points

from .errors import CosimError


def kinds():
    """{kind: entry point} of the registered figure kinds."""
    return {point.name: point for point in entry_points(group="cosim.figures")}


SIGNAL_KEYS = ("signal", "position", "reference")     # keys of a kind that name signals


def validate(spec, diagram):
    """CosimError unless a [figures] table has a known kind, known keys and recorded signals."""
    from .metrics import check_signal
    if not isinstance(spec, dict):
        raise CosimError(f"[figures] must be a table, got {type(spec).__name__}")
    kind = spec.get("kind", "signals")
    if kind == "signals":
        unknown = sorted(set(spec) - {"kind", "signals"})
        if unknown:
            raise CosimError(f"[figures]: unknown key '{unknown[0]}' for kind \"signals\" "
                             f"(known: kind, signals)")
    elif kind not in kinds():
        raise CosimError(f"[figures]: unknown kind {kind!r} (one of signals, "
                         f"{', '.join(sorted(kinds()))})")
    defaults = {}
    if kind != "signals":       # the keys of a registered kind: its drawing function's keywords
        import inspect
        parameters = {name: p for name, p in
                      inspect.signature(kinds()[kind].load()).parameters.items()
                      if p.kind == p.KEYWORD_ONLY or (p.kind == p.POSITIONAL_OR_KEYWORD and
                                                      name not in ("result", "path", "title"))}
        known = {"kind", "compare", "compare_label"} | set(parameters)
        unknown = sorted(set(spec) - known)
        if unknown:
            raise CosimError(f"[figures]: unknown key '{unknown[0]}' for kind \"{kind}\" "
                             f"(known: {', '.join(sorted(known))})")
        defaults = {k: parameters[k].default for k in SIGNAL_KEYS if k in parameters
                    and isinstance(parameters[k].default, str)}  # drawn when the table omits them
    names = spec.get("signals", [])
    if not isinstance(names, list):
        raise CosimError("[figures] signals: must be a list of signal names")
    for name in names:
        check_signal(name, diagram, "[figures]")
    for key, name in {**defaults, **spec}.items():
        if key in SIGNAL_KEYS:
            check_signal(name, diagram, f"[figures] {key}" + ("" if key in spec else
                                                              f" (default of kind {kind})"))
    for key in ("compare", "compare_label"):
        if key in spec and not isinstance(spec[key], str):
            raise CosimError(f"[figures] {key}: must be a string, got {spec[key]!r}")
    if "compare" in spec:
        compare_path(spec["compare"], diagram)


def compare_path(name, diagram):
    """The diagram file a [figures] `compare` names, relative to the diagram's own file: in its
    folder or below (the rule of subsystem files) and a file (CosimError otherwise)."""
    import os
    base = os.path.dirname(os.path.realpath(diagram.source)) if diagram.source else os.getcwd()
    path = os.path.normpath(os.path.join(base, name))
    if os.path.commonpath([base, os.path.realpath(path)]) != base:
        raise CosimError(f"[figures] compare: '{name}' lies outside the diagram's folder {base} "
                         f"(the diagram it names must lie in it or below)")
    if not os.path.isfile(path):
        raise CosimError(f"[figures] compare: '{name}': no such diagram file in {base}")
    return path


def draw(diagram, result, path, load=None):
    """Draw the diagram's figure of `result` to `path`; returns path. load(path) -> Diagram
    loads the diagram a [figures] table names in `compare` (cosim.load)."""
    spec = dict(getattr(diagram, "figures", {}) or {})
    kind = spec.pop("kind", "signals")
    if kind == "signals":
        result.plot(path, spec.get("signals"), title=diagram.name)
        return path
    registered = kinds()
    if kind not in registered:
        raise CosimError(f"[figures]: unknown kind {kind!r} (one of signals, {', '.join(sorted(registered))})")
    if "compare" in spec:          # another diagram to draw beside this run, e.g. the simulation
        signals = [spec[k] for k in SIGNAL_KEYS if k in spec]
        spec["compare"] = _run_compare(diagram, spec.pop("compare"), spec.pop("compare_label", None),
                                       load, signals)
    registered[kind].load()(result, path, title=diagram.name, **spec)
    return path


def _run_compare(diagram, path, label, load, signals):
    """The run of another diagram (its path relative to this one's file) to draw beside; it
    must log the figure's signals (checked before it runs)."""
    from .metrics import check_signal
    other = load(compare_path(path, diagram))
    for name in signals:
        check_signal(name, other, f"[figures] compare '{path}'")
    result = other.simulate()
    result.info["label"] = label or other.name
    return result
