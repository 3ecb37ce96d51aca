"""Markdown for the results: the machine, the main table, the scaling sections."""
import importlib.metadata
import os
import platform
import sys

PACKAGES = ("numpy", "scipy", "numba", "control", "bdsim", "pathsim", "fmpy", "sympy")


def machine():
    """Lines describing the machine and the software."""
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    versions = []
    for name in PACKAGES:
        try:
            versions.append(f"{name} {importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{name} (not installed)")
    return [f"- machine: {os.cpu_count()} cores (nproc {len(os.sched_getaffinity(0))}), {cpu}, "
            f"{platform.system()} {platform.release()}",
            f"- Python {sys.version.split()[0]}; " + ", ".join(versions)]


def _fmt(value, spec):
    return "-" if value is None else format(value, spec)


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def main_table(rows, baseline_name):
    base = {r.experiment: r.wall for r in rows if r.impl == baseline_name and r.wall}
    header = ["implementation", "experiment", "simulated (s)", "median wall (s)", "runs",
              "speed-up over (b)", "rhs calls", "real-time factor", "compile cold (s)",
              "compile warm (s)", "final qa vs reference (deg)", "note"]
    out = []
    for r in rows:
        speed = base.get(r.experiment) / r.wall if r.wall and base.get(r.experiment) else None
        note = " ".join(s for s in (f"solver {r.solver}" if r.solver else "", r.note) if s)
        out.append([r.impl, r.experiment, f"{r.t_end:g}", _fmt(r.wall, ".4g"),
                    str(len(r.runs)) if r.runs else "-", _fmt(speed, ".3g"),
                    _fmt(r.n_rhs, "d"), _fmt(r.realtime_factor, ".3g"),
                    _fmt(r.compile_cold, ".3g"), _fmt(r.compile_warm, ".3g"),
                    _fmt(r.agreement, ".2g"), note])
    return table(header, out)


def document(title, rows, baseline_name, notes, sections, extra):
    lines = [f"# {title}", ""] + machine() + [""]
    lines += main_table(rows, baseline_name) + [""]
    lines += [f"- {n}" for n in notes + extra]
    for name, header, body, sec_notes in sections:
        lines += ["", f"## {name}", ""]
        if body:
            lines += table(header, body) + [""]
        lines += [f"- {n}" for n in sec_notes]
    return "\n".join(lines) + "\n"
