"""The limits of a sweep's specification, checked before anything is allocated or run: the
number of runs, the size of a cases file and of the journal, seeds, batches, schedulers and
the simulation options; each refusal is one CosimError naming the option or file."""
import math
import numbers
from urllib.parse import urlsplit

from cosim.errors import CosimError

MAX_RUNS = 100_000                 # runs of one sweep (grid x cases x samples)
MAX_CASES_BYTES = 16 * 2**20       # a --cases file
MAX_JOURNAL_BYTES = 256 * 2**20    # OUT/runs.jsonl read back
SCHEMES = ("tcp", "tls")           # Dask scheduler addresses: tcp://HOST:PORT, tls://HOST:PORT
OPTIONS = ("t_end", "solver", "rtol", "atol", "max_step", "output_interval", "fast",
           "force_solver", "coupling")      # simulate()'s options


def runs(count, what):
    """CosimError when `count` runs (of `what`: "--grid", "the cases", ...) exceed MAX_RUNS."""
    if count > MAX_RUNS:
        raise CosimError(f"sweep: {what} make {count:.4g} runs (at most {MAX_RUNS})")


def whole(value, option, low=0):
    """CosimError unless value is a whole number >= low (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise CosimError(f"{option} must be a whole number >= {low}, got {value!r}")
    return int(value)


def finite(values, where):
    """CosimError unless every value is a finite number."""
    for v in values:
        if not math.isfinite(v):
            raise CosimError(f"{where}: {v} is not a finite number")


def scheduler(address):
    """CosimError unless address is local, sync or SCHEME://HOST:PORT of SCHEMES."""
    if address in ("local", "sync"):
        return
    text = str(address)
    hint = "give local, sync or an address tcp://HOST:PORT"
    try:
        parts = urlsplit(text)
        port = parts.port
    except ValueError as exc:
        raise CosimError(f"--scheduler {text!r}: {exc} ({hint})") from None
    if parts.scheme not in SCHEMES or not parts.hostname or port is None or port == 0 \
            or parts.path not in ("", "/") or parts.query or parts.fragment or parts.username:
        raise CosimError(f"--scheduler {text!r}: {hint}")


def options(values):
    """CosimError unless every simulate() option is known and within the settings' rule."""
    from cosim.diagram import setting_error
    for key, value in values.items():
        if key not in OPTIONS:
            raise CosimError(f"sweep: unknown simulation option '{key}' (known: {', '.join(OPTIONS)})")
        if key == "coupling":
            from cosim.fmi.coupling import parse
            parse(value, "sweep: ")
            continue
        if key not in ("solver", "fast", "force_solver") and value is not None and (
                isinstance(value, bool) or not isinstance(value, numbers.Real)):
            raise CosimError(f"sweep: '{key}' must be a number, got {value!r}")
        problem = setting_error(key, value)
        if problem:
            raise CosimError(f"sweep: {'--t-end' if key == 't_end' else 'option'}: {problem}")


def journal_row(row, where):
    """CosimError unless `row` (read back from a journal) has the shape of a run's row:
    run_id (12 hex digits), params (a table), status (text), wall_s and metrics (numbers)."""
    problem = None
    if not isinstance(row, dict):
        problem = f"a {type(row).__name__}, not a table"
    elif not isinstance(row.get("run_id"), str) or len(row["run_id"]) != 12 or \
            not all(c in "0123456789abcdef" for c in row["run_id"]):
        problem = f"run_id {row.get('run_id')!r} is not 12 hex digits"
    elif not isinstance(row.get("params"), dict):
        problem = "'params' is not a table"
    elif not isinstance(row.get("status"), str):
        problem = "'status' is not text"
    else:
        for key, value in row.items():
            if key not in ("run_id", "params", "status") and value is not None and (
                    isinstance(value, bool) or not isinstance(value, (int, float))):
                problem = f"'{key}' is {value!r}, not a number"
                break
    if problem:
        raise CosimError(f"{where}: not a row of a sweep journal ({problem}); move the file away "
                         f"to run the sweep afresh")
