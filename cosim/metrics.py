"""The seed's figures of merit: stationary error and overshoot of steps, tool-path error (6.11)."""
import numpy as np

from .errors import CosimError


STEP_KEYS = {"kind", "name", "signal", "reference"}
PATH_KEYS = {"kind", "name", "position", "reference"}


def step_metrics(time, actual, reference, band=0.02):
    """Per element: stationary error and overshoot in percent of the step, rise and
    settling time (s).

    The step is reference(t_end) - actual(0); stationary error = |reference(t_end) -
    actual(t_end)| / |step|; overshoot = the largest excursion of actual beyond
    reference(t_end), in the direction of the step, over |step| (0 if none). Times count
    from the start of the step (where the reference first moves halfway, else t = 0): rise
    time from 10 % to 90 % of the step, settling time until actual stays within `band`
    of the step around reference(t_end) (None if it never rises or settles).
    """
    time = np.asarray(time, float)
    actual = np.atleast_2d(np.asarray(actual, float).T).T
    reference = np.atleast_2d(np.asarray(reference, float).T).T
    out = []
    for j in range(actual.shape[1]):
        y, r = actual[:, j], reference[:, j]
        step = r[-1] - y[0]
        if abs(step) < 1e-12:
            out.append({"step": 0.0, "stationary_error_pct": None, "overshoot_pct": None,
                        "rise_time_s": None, "settling_time_s": None,
                        "final": float(y[-1]), "reference": float(r[-1])})
            continue
        beyond = np.max(np.sign(step) * (y - r[-1]))
        moved = np.flatnonzero(np.abs(r - r[0]) >= 0.5 * abs(r[-1] - r[0]))
        t0 = time[moved[0]] if abs(r[-1] - r[0]) > 1e-12 * abs(step) else time[0]
        progress = np.sign(step) * (y - y[0]) / abs(step)
        lo, hi = np.flatnonzero(progress >= 0.1), np.flatnonzero(progress >= 0.9)
        rise = float(time[hi[0]] - time[lo[0]]) if lo.size and hi.size else None
        outside = np.flatnonzero(np.abs(y - r[-1]) > band * abs(step))
        if outside.size == 0:
            settling = 0.0
        elif outside[-1] == len(y) - 1:
            settling = None
        else:
            settling = float(time[outside[-1] + 1] - t0)
        out.append({"step": float(step),
                    "stationary_error_pct": float(abs(r[-1] - y[-1]) / abs(step) * 100.0),
                    "overshoot_pct": float(max(0.0, beyond) / abs(step) * 100.0),
                    "rise_time_s": rise, "settling_time_s": settling,
                    "final": float(y[-1]), "reference": float(r[-1])})
    return out


def path_metrics(time, position, reference):
    """Tool-path figures: error (6.11) max and RMS (m), final error (m), peak speed (m/s)."""
    p, r = np.asarray(position, float), np.asarray(reference, float)
    error = np.linalg.norm(r - p, axis=1)
    speed = np.linalg.norm(np.gradient(p, time, axis=0), axis=1) if len(time) > 1 else np.zeros(1)
    return {"max_error_m": float(error.max()), "rms_error_m": float(np.sqrt(np.mean(error**2))),
            "final_error_m": float(error[-1]), "peak_speed_m_s": float(speed.max())}


def path_error(position, reference):
    """e(t) = |p_ref - p| (6.11), m."""
    return np.linalg.norm(np.asarray(reference, float) - np.asarray(position, float), axis=1)


def compute(result, spec):
    """Metrics a diagram's [metrics] table (or [[metrics]] tables) asks for: kind "step" or "path"."""
    if not spec:
        raise CosimError("the diagram has no [metrics] table (kind = \"step\" with signal and "
                         "reference, or kind = \"path\" with position and reference)")
    specs = spec if isinstance(spec, list) else [spec]
    out = {}
    for item in specs:
        kind = item.get("kind")
        try:
            if kind == "step":
                rows = step_metrics(result.time, result[item["signal"]], result[item["reference"]])
                out["joints" if item.get("name") is None else item["name"]] = rows
            elif kind == "path":
                out["path" if item.get("name") is None else item["name"]] = path_metrics(
                    result.time, result[item["position"]], result[item["reference"]])
            else:
                raise CosimError(f"[metrics]: unknown kind {kind!r} (\"step\" or \"path\")")
        except KeyError as exc:
            raise CosimError(f"[metrics]: {exc.args[0]}") from None
    return out


def validate(spec, diagram):
    """CosimError unless a [metrics] table (or [[metrics]] tables) has the right shape, known
    keys and signals the run records."""
    specs = spec if isinstance(spec, list) else [spec]
    for item in specs:
        if not isinstance(item, dict):
            raise CosimError("[metrics] must be a table (or [[metrics]] tables), got "
                             f"{type(item).__name__}")
        kind = item.get("kind")
        keys = {"step": STEP_KEYS, "path": PATH_KEYS}.get(kind)
        if keys is None:
            raise CosimError(f"[metrics]: unknown kind {kind!r} (\"step\" or \"path\")")
        unknown = sorted(set(item) - keys)
        if unknown:
            raise CosimError(f"[metrics]: unknown key '{unknown[0]}' for kind \"{kind}\" "
                             f"(known: {', '.join(sorted(keys))})")
        for key in sorted(keys - {"kind", "name"}):
            if key not in item:
                raise CosimError(f"[metrics]: kind \"{kind}\" needs '{key}'")
            check_signal(item[key], diagram, f"[metrics] {key}")


def check_signal(name, diagram, what):
    """CosimError unless `name` is a signal the run of `diagram` records."""
    from .diagram import Ref, _resolve_logged
    if not isinstance(name, str):
        raise CosimError(f"{what}: must be a signal name, got {name!r}")
    ref = Ref.parse(name, f"{what}: ")
    try:
        _resolve_logged(diagram, "", ref, "")
    except CosimError as exc:
        raise CosimError(f"{what}: no signal '{name}' ({exc})") from None
    if diagram.logged and not any(r.block == ref.block and r.port == ref.port and
                                  (r.index is None or r.index == ref.index)
                                  for r in diagram.logged):
        raise CosimError(f"{what}: '{name}' is not logged (add it to log)")


def table(values, result, spec):
    """The metrics of compute() as a text table with units, for people."""
    specs = spec if isinstance(spec, list) else [spec]
    lines = []
    for item, (name, value) in zip(specs, values.items()):
        if item.get("kind") == "step":
            unit = result.units.get(item["signal"], "")
            lines.append(f"{name}: step of {item['signal']} to {item['reference']}"
                         + (f" [{unit}]" if unit else ""))
            head = ("element", "stationary error %", "overshoot %", "rise time s",
                    "settling time s", f"final {unit}".strip(), f"reference {unit}".strip())
            rows = [head]
            for j, row in enumerate(value):
                label = f"{item['signal']}[{j + 1}]" if len(value) > 1 else item["signal"]
                rows.append((label, _num(row["stationary_error_pct"]), _num(row["overshoot_pct"]),
                             _num(row["rise_time_s"]), _num(row["settling_time_s"]),
                             _num(row["final"]), _num(row["reference"])))
            widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
            lines += ["  " + "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                       for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
        else:
            lines.append(f"{name}: tool path {item['position']} against {item['reference']}")
            for key, label, scale, unit in (("max_error_m", "path error, max", 1e3, "mm"),
                                            ("rms_error_m", "path error, RMS", 1e3, "mm"),
                                            ("final_error_m", "final error", 1e3, "mm"),
                                            ("peak_speed_m_s", "peak speed", 1e2, "cm/s")):
                lines.append(f"  {label:<16} {_num(value[key] * scale):>10} {unit}")
    return "\n".join(lines)


def _num(value):
    return "-" if value is None else f"{value:.4g}"
