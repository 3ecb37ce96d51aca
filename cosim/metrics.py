"""The seed's figures of merit: stationary error and overshoot of steps, tool-path error (6.11)."""
import numpy as np

from .errors import CosimError


def step_metrics(time, actual, reference):
    """Per element: stationary error and overshoot in percent of the step.

    The step is reference(t_end) - actual(0); stationary error = |reference(t_end) -
    actual(t_end)| / |step|; overshoot = the largest excursion of actual beyond
    reference(t_end), in the direction of the step, over |step| (0 if none).
    """
    actual = np.atleast_2d(np.asarray(actual, float).T).T
    reference = np.atleast_2d(np.asarray(reference, float).T).T
    out = []
    for j in range(actual.shape[1]):
        y, r = actual[:, j], reference[:, j]
        step = r[-1] - y[0]
        if abs(step) < 1e-12:
            out.append({"step": 0.0, "stationary_error_pct": None, "overshoot_pct": None,
                        "final": float(y[-1]), "reference": float(r[-1])})
            continue
        beyond = np.max(np.sign(step) * (y - r[-1]))
        out.append({"step": float(step),
                    "stationary_error_pct": float(abs(r[-1] - y[-1]) / abs(step) * 100.0),
                    "overshoot_pct": float(max(0.0, beyond) / abs(step) * 100.0),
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
